// Builds the viewer into ONE self-contained page, OUTDIR/gestyle-viewer.html:
// the app and three.js bundled by esbuild as an IIFE and inlined in a
// <script>, the stylesheet inlined in a <style>. Nothing is loaded from any
// other file or host, so the page works from file:// and offline.
//
// `gestyle view` fills the page's <!--gestyle:motions--> marker (exactly one
// in the output) with the motions to show; opened as built, the page offers
// a file picker instead.
//
// usage: node build.mjs OUTDIR
import { build } from 'esbuild';
import { mkdir, readFile, rename, writeFile } from 'node:fs/promises';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const outDir = path.resolve(process.argv[2] || path.join(here, 'dist'));
const MARKER = '<!--gestyle:motions-->';

function fail(message) {
  console.error(`viewer build: ${message}`);
  process.exit(1);
}

// Inline text must not end its element early or open an HTML comment
// inside it (which changes how the parser scans for the end tag).
function checkInline(text, tag, what) {
  const lower = text.toLowerCase();
  for (const bad of [`</${tag}`, '<!--']) {
    const at = lower.indexOf(bad);
    if (at >= 0) {
      fail(`${what} contains "${bad}" at offset ${at}; it cannot be inlined in <${tag}>`);
    }
  }
}

const result = await build({
  entryPoints: [path.join(here, 'src/main.js')],
  bundle: true,
  format: 'iife',
  platform: 'browser',
  target: ['es2020'],
  minify: true,
  legalComments: 'none',
  write: false,
  logLevel: 'warning',
});
const js = result.outputFiles[0].text;
const css = await readFile(path.join(here, 'src/style.css'), 'utf8');
const template = await readFile(path.join(here, 'src/index.html'), 'utf8');
checkInline(js, 'script', 'the JavaScript bundle');
checkInline(css, 'style', 'the stylesheet');
for (const [marker, count] of [['<!--gestyle:css-->', 1], ['<!--gestyle:js-->', 1], [MARKER, 1]]) {
  const n = template.split(marker).length - 1;
  if (n !== count) fail(`src/index.html has ${n} ${marker} markers, expected ${count}`);
}
const html = template
  .replace('<!--gestyle:css-->', () => `<style>\n${css}</style>`)
  .replace('<!--gestyle:js-->', () => `<script>${js}</script>`);
if (html.split(MARKER).length !== 2) fail(`the page must contain ${MARKER} exactly once`);

await mkdir(outDir, { recursive: true });
const out = path.join(outDir, 'gestyle-viewer.html');
// Written beside and renamed, so a reader never sees half a page.
await writeFile(`${out}.tmp`, html);
await rename(`${out}.tmp`, out);
console.log(`viewer build: wrote ${out} (${(html.length / 1024).toFixed(0)} KiB)`);
