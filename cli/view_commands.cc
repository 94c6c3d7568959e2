// `gestyle view`: one self-contained HTML page that plays BVH motions side
// by side (the browser viewer built from viewer/, with the motions inlined),
// and an SVG plot of each clip's pose distance from its first pose (the
// paper's Figure 1).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "commands.h"
#include "common.h"
#include "gestyle/atomic_file.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/dataset_names.h"
#include "gestyle/motion/pose_distance.h"
#include "gestyle/motion/rig.h"
#include "gestyle/text.h"
#include "nlohmann/json.hpp"

#ifndef GESTYLE_VIEWER_BUILD_DIR
#define GESTYLE_VIEWER_BUILD_DIR ""
#endif
#ifndef GESTYLE_VIEWER_INSTALL_DIR
#define GESTYLE_VIEWER_INSTALL_DIR ""
#endif

namespace gestyle::cli {
namespace {

namespace fs = std::filesystem;

constexpr char kBundleName[] = "gestyle-viewer.html";
constexpr char kMarker[] = "<!--gestyle:motions-->";
constexpr int kMaxMotions = 16;
constexpr std::int64_t kMaxBundleBytes = std::int64_t{64} << 20;
// A page much larger than this is more than a browser tab loads comfortably.
constexpr std::size_t kMaxPageBytes = std::size_t{256} << 20;

// The plot's and the viewer's colours, in the same order (viewer.js PALETTE).
constexpr const char* kPalette[] = {
    "#4e79a7", "#e15759", "#59a14f", "#f28e2b", "#b07aa1",
    "#76b7b2", "#edc948", "#ff9da7", "#9c755f", "#bab0ac",
};

absl::StatusOr<std::string> ReadTextFile(const fs::path& path,
                                         std::int64_t max_bytes) {
  std::error_code ec;
  const std::uintmax_t size = fs::file_size(path, ec);
  if (ec) {
    return absl::NotFoundError(
        absl::StrCat("cannot read ", path.string(), ": ", ec.message()));
  }
  if (size > static_cast<std::uintmax_t>(max_bytes)) {
    return absl::InvalidArgumentError(absl::StrCat(
        path.string(), " is ", size, " bytes, over the limit of ", max_bytes));
  }
  std::ifstream in(path, std::ios::binary);
  std::string text(static_cast<std::size_t>(size), '\0');
  if (!in || !in.read(text.data(), static_cast<std::streamsize>(size))) {
    return absl::NotFoundError(absl::StrCat("cannot read ", path.string()));
  }
  return text;
}

// A browser or a watcher reloading the page never sees half a file.
absl::Status WriteTextFile(const fs::path& path, std::string_view text) {
  const absl::Status s = WriteFileAtomically(path, text);
  if (s.ok()) return s;
  return absl::Status(s.code(), absl::StrCat("cannot write ", s.message()));
}

// Where the built viewer may be: --viewer-dir or $GESTYLE_VIEWER_DIR alone
// when given; otherwise this build's output, the configured install
// location, and share/gestyle/viewer beside a relocated installation.
std::vector<fs::path> BundleCandidates(const options::Values& args,
                                       std::string* origin) {
  if (std::optional<std::string> dir = args.Get("viewer-dir")) {
    *origin = "--viewer-dir";
    return {fs::path(*dir) / kBundleName};
  }
  if (const char* env = std::getenv("GESTYLE_VIEWER_DIR");
      env != nullptr && *env != '\0') {
    *origin = "GESTYLE_VIEWER_DIR";
    return {fs::path(env) / kBundleName};
  }
  origin->clear();
  std::vector<fs::path> out;
  for (const char* dir :
       {GESTYLE_VIEWER_BUILD_DIR, GESTYLE_VIEWER_INSTALL_DIR}) {
    if (*dir != '\0') out.push_back(fs::path(dir) / kBundleName);
  }
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    out.push_back(exe.parent_path().parent_path() / "share" / "gestyle" /
                  "viewer" / kBundleName);
  }
  return out;
}

absl::StatusOr<std::string> LoadBundle(const options::Values& args,
                                       fs::path* found) {
  std::string origin;
  const std::vector<fs::path> candidates = BundleCandidates(args, &origin);
  for (const fs::path& p : candidates) {
    std::error_code ec;
    if (!fs::is_regular_file(p, ec)) continue;
    absl::StatusOr<std::string> text = ReadTextFile(p, kMaxBundleBytes);
    if (!text.ok()) return text.status();
    std::size_t first = text->find(kMarker);
    if (first == std::string::npos ||
        text->find(kMarker, first + 1) != std::string::npos) {
      return absl::FailedPreconditionError(absl::StrCat(
          p.string(), " is not a gestyle viewer build: it must contain ",
          kMarker,
          " exactly once; rebuild it with: cmake --build BUILD_DIR "
          "--target gestyle_viewer"));
    }
    *found = p;
    return text;
  }
  std::vector<std::string> looked;
  for (const fs::path& p : candidates) looked.push_back(p.string());
  return absl::FailedPreconditionError(absl::StrCat(
      "the viewer bundle ", kBundleName, " is missing: looked for ",
      absl::StrJoin(looked, ", "),
      origin.empty() ? "" : absl::StrCat(" (from ", origin, ")"),
      ". It is built by the CMake target gestyle_viewer, which exists when "
      "Node.js and npm are installed (Debian: apt-get install nodejs npm) and "
      "fetches its packages from the npm registry: install them, re-run cmake, "
      "then `cmake --build BUILD_DIR --target gestyle_viewer`; or point "
      "--viewer-dir or GESTYLE_VIEWER_DIR at a directory holding ",
      kBundleName, ". (--plot works without the viewer.)"));
}

// JSON that is safe inside <script type="application/json">: no "</script",
// "<!--" or "<script" can appear once '<' is escaped; '>' and '&' are
// escaped as well for parsers that look for "-->" or entities. These
// characters only occur inside JSON strings, where \uXXXX means the same.
std::string JsonForScript(const nlohmann::json& value) {
  const std::string raw =
      value.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  std::string out;
  out.reserve(raw.size() + raw.size() / 16);
  for (std::size_t i = 0; i < raw.size(); ++i) {
    const char c = raw[i];
    if (c == '<') {
      out += "\\u003c";
    } else if (c == '>') {
      out += "\\u003e";
    } else if (c == '&') {
      out += "\\u0026";
    } else if (c == '\xe2' && i + 2 < raw.size() && raw[i + 1] == '\x80' &&
               (raw[i + 2] == '\xa8' || raw[i + 2] == '\xa9')) {
      // U+2028 / U+2029: line terminators in older JavaScript.
      out += raw[i + 2] == '\xa8' ? "\\u2028" : "\\u2029";
      i += 2;
    } else {
      out += c;
    }
  }
  return out;
}

// What a motion is in the call: `gestyle view CONTENT [RESULT ...] --style
// S ...` shows the content input, its stylized results and the style clips;
// without --style the motions are just shown (kNone).
enum class Role { kNone, kContent, kResult, kStyle };

const char* RoleName(Role role) {
  switch (role) {
    case Role::kContent:
      return "content";
    case Role::kResult:
      return "result";
    case Role::kStyle:
      return "style";
    case Role::kNone:
      break;
  }
  return "";
}

struct Shown {
  std::string file;
  Role role = Role::kNone;
  std::string label;  // the motion's own name: "bye normal", "happy"
  std::string style;  // a result's style clip label
};

// With a role, a short name for a file named as the data set's are
// (dataset-1_bye_happy_001.bvh: "bye happy" as content, "happy" as a
// style); else the file's stem.
std::string DefaultLabel(const std::string& file, Role role) {
  std::optional<motion::ClipName> n;
  if (role != Role::kNone) n = motion::ParseClipName(file);
  if (n) {
    return role == Role::kStyle ? n->style
                                : absl::StrCat(n->content, " ", n->style);
  }
  return fs::path(file).stem().string();
}

// The label with its role, as the plot and the summary line show it.
std::string RoleLabel(const Shown& s) {
  switch (s.role) {
    case Role::kContent:
      return absl::StrCat("content: ", s.label);
    case Role::kStyle:
      return absl::StrCat("style clip: ", s.label);
    case Role::kResult:
    case Role::kNone:
      break;
  }
  return s.label;
}

// 1, 2 or 5 times a power of ten, at least `x` (x > 0).
double NiceStep(double x) {
  const double p = std::pow(10.0, std::floor(std::log10(x)));
  const double m = x / p;
  return (m <= 1.0 ? 1.0 : m <= 2.0 ? 2.0 : m <= 5.0 ? 5.0 : 10.0) * p;
}

struct Series {
  std::string label;
  double fps;
  std::vector<double> values;
};

std::string Number(double v) {
  // Ticks are multiples of a nice step; %g drops the float noise.
  if (std::abs(v) < 1e-12) v = 0.0;
  return absl::StrFormat("%g", v);
}

// Long labels are cut to fit the legend column; the full label stays in
// the polyline's tooltip.
std::string LegendText(const Series& s) {
  constexpr std::size_t kMaxBytes = 26;
  std::string text = s.label;
  if (text.size() > kMaxBytes) {
    // Never split a UTF-8 sequence.
    text =
        absl::StrCat(text.substr(0, Utf8CutLength(text, kMaxBytes - 3)), "...");
  }
  return s.values.empty() ? absl::StrCat(text, " (no frames)") : text;
}

// `m` in the world the viewer and the plot take every motion in,
// centimetres and Y up, from its rig's units and up axis: every offset and
// translation scaled, and the root turned from Z up to Y up (the root's
// global transform is the whole body's).
void ToViewerWorld(const motion::RigInfo& rig, motion::Motion* m) {
  const double scale = rig.units == motion::Units::kMetres ? 100.0 : 1.0;
  const Eigen::Quaterniond turn =
      rig.up == motion::UpAxis::kZ
          ? Eigen::Quaterniond(Eigen::AngleAxisd(-std::numbers::pi / 2,
                                                 Eigen::Vector3d::UnitX()))
          : Eigen::Quaterniond::Identity();
  if (scale == 1.0 && rig.up != motion::UpAxis::kZ) return;
  std::vector<motion::Joint> joints = m->skeleton.joints();
  for (motion::Joint& j : joints) {
    j.offset *= scale;
    if (j.end_site) *j.end_site *= scale;
    if (j.parent < 0) j.offset = turn * j.offset;
  }
  m->skeleton = motion::Skeleton(std::move(joints));
  for (int f = 0; f < m->num_frames; ++f) {
    for (int j = 0; j < m->num_joints(); ++j) {
      Eigen::Vector3d& t = m->translation(f, j);
      t *= scale;
      if (m->skeleton.parent(j) < 0) {
        t = turn * t;
        m->rotation(f, j) = turn * m->rotation(f, j);
      }
    }
  }
}

// The plot's geometry (PlotSvg).
constexpr double kPlotW = 900, kPlotH = 470, kPlotLeft = 76, kPlotRight = 220,
                 kPlotTop = 62, kPlotBottom = 56;

// The plot's axes: time [0, xend] across in steps of xstep, distance
// [0, yend] up in steps of ystep.
struct PlotAxes {
  double xstep, xend, ystep, yend;
  double X(double t) const {
    return kPlotLeft + (kPlotW - kPlotLeft - kPlotRight) * t / xend;
  }
  double Y(double v) const {
    return kPlotTop + (kPlotH - kPlotTop - kPlotBottom) * (1.0 - v / yend);
  }
};

// Axes on round steps that hold every series whole.
PlotAxes FitPlotAxes(const std::vector<Series>& series) {
  double tmax = 0, vmax = 0;
  for (const Series& s : series) {
    if (s.values.empty()) continue;
    tmax = std::max(tmax, (s.values.size() - 1) / s.fps);
    for (double v : s.values) vmax = std::max(vmax, v);
  }
  PlotAxes axes;
  axes.xstep = NiceStep(tmax > 0 ? tmax / 8 : 0.125);
  axes.xend =
      std::max(axes.xstep, std::ceil(tmax / axes.xstep - 1e-9) * axes.xstep);
  axes.ystep = NiceStep(vmax > 0 ? vmax / 5 : 0.2);
  axes.yend =
      std::max(axes.ystep, std::ceil(vmax / axes.ystep - 1e-9) * axes.ystep);
  return axes;
}

// What the plotted distance is, for the subtitle.
std::string PlotDefinition(bool rotation, int joint_count_min,
                           int joint_count_max) {
  const std::string joints =
      joint_count_min == joint_count_max
          ? absl::StrCat(joint_count_min)
          : absl::StrCat(joint_count_min, "-", joint_count_max);
  return rotation
             ? absl::StrCat("mean over the ", joints,
                            " BVH joints of the geodesic angle between the "
                            "local rotations at t and at frame 0")
             : absl::StrCat("mean over the ", joints,
                            " BVH joints of |p(t) - p(0)|, global positions by "
                            "forward kinematics, in metres (from the clip's "
                            "units)");
}

// The grid, the ticks' labels, the axes and their titles.
void WritePlotAxes(const PlotAxes& a, bool rotation, std::ostringstream& o) {
  o << "<g stroke=\"#e3e6ea\" stroke-width=\"1\">\n";
  for (double t = 0; t <= a.xend + 1e-9 * a.xend; t += a.xstep) {
    o << absl::StrFormat(
        "<line x1=\"%.2f\" y1=\"%.2f\" x2=\"%.2f\" y2=\"%.2f\"/>\n", a.X(t),
        a.Y(0), a.X(t), a.Y(a.yend));
  }
  for (double v = 0; v <= a.yend + 1e-9 * a.yend; v += a.ystep) {
    o << absl::StrFormat(
        "<line x1=\"%.2f\" y1=\"%.2f\" x2=\"%.2f\" y2=\"%.2f\"/>\n", a.X(0),
        a.Y(v), a.X(a.xend), a.Y(v));
  }
  o << "</g>\n<g fill=\"#333333\">\n";
  for (double t = 0; t <= a.xend + 1e-9 * a.xend; t += a.xstep) {
    o << absl::StrFormat(
        "<text x=\"%.2f\" y=\"%.2f\" text-anchor=\"middle\">%s</text>\n",
        a.X(t), a.Y(0) + 18, Number(t));
  }
  for (double v = 0; v <= a.yend + 1e-9 * a.yend; v += a.ystep) {
    o << absl::StrFormat(
        "<text x=\"%.2f\" y=\"%.2f\" text-anchor=\"end\">%s</text>\n",
        a.X(0) - 8, a.Y(v) + 4, Number(v));
  }
  o << "</g>\n";
  o << absl::StrFormat(
      "<g stroke=\"#333333\" stroke-width=\"1\"><line x1=\"%.2f\" y1=\"%.2f\" "
      "x2=\"%.2f\" y2=\"%.2f\"/><line x1=\"%.2f\" y1=\"%.2f\" x2=\"%.2f\" "
      "y2=\"%.2f\"/></g>\n",
      a.X(0), a.Y(0), a.X(a.xend), a.Y(0), a.X(0), a.Y(0), a.X(0), a.Y(a.yend));
  o << absl::StrFormat(
      "<text x=\"%.2f\" y=\"%.2f\" text-anchor=\"middle\">time (s)</text>\n",
      kPlotLeft + (kPlotW - kPlotLeft - kPlotRight) / 2, kPlotH - 14);
  o << absl::StrFormat(
      "<text transform=\"translate(18 %.2f) rotate(-90)\" "
      "text-anchor=\"middle\">%s</text>\n",
      kPlotTop + (kPlotH - kPlotTop - kPlotBottom) / 2,
      rotation ? "mean joint angle (degrees)" : "mean joint distance (m)");
}

// Series `i`'s polyline and its legend entry.
void WritePlotSeries(const Series& s, std::size_t i, const PlotAxes& a,
                     std::ostringstream& o) {
  const char* color = kPalette[i % std::size(kPalette)];
  if (!s.values.empty()) {
    std::string points;
    for (std::size_t f = 0; f < s.values.size(); ++f) {
      absl::StrAppendFormat(&points, "%s%.2f,%.2f", f == 0 ? "" : " ",
                            a.X(f / s.fps), a.Y(s.values[f]));
    }
    o << absl::StrFormat(
        "<polyline fill=\"none\" stroke=\"%s\" stroke-width=\"2\" "
        "stroke-linejoin=\"round\" points=\"%s\"><title>%s</title>"
        "</polyline>\n",
        color, points, XmlEscape(s.label));
  }
  const double ly = kPlotTop + 8 + 22.0 * i;
  const double lx = kPlotW - kPlotRight + 20;
  o << absl::StrFormat(
      "<line x1=\"%.2f\" y1=\"%.2f\" x2=\"%.2f\" y2=\"%.2f\" stroke=\"%s\" "
      "stroke-width=\"3\"/>\n<text x=\"%.2f\" y=\"%.2f\">%s</text>\n",
      lx, ly, lx + 24, ly, color, lx + 32, ly + 4, XmlEscape(LegendText(s)));
}

std::string PlotSvg(const std::vector<Series>& series, bool rotation,
                    int joint_count_min, int joint_count_max) {
  const PlotAxes axes = FitPlotAxes(series);
  std::ostringstream o;
  o << absl::StrFormat(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%g\" height=\"%g\" "
      "viewBox=\"0 0 %g %g\" font-family=\"sans-serif\" font-size=\"12\">\n",
      kPlotW, kPlotH, kPlotW, kPlotH);
  o << "<title>Pose distance from the first pose</title>\n";
  o << "<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n";
  o << absl::StrFormat(
      "<text x=\"%g\" y=\"24\" font-size=\"16\" font-weight=\"bold\">Pose "
      "distance from the first pose</text>\n",
      kPlotLeft);
  o << absl::StrFormat(
      "<text x=\"%g\" y=\"44\" fill=\"#555555\">%s</text>\n", kPlotLeft,
      XmlEscape(PlotDefinition(rotation, joint_count_min, joint_count_max)));
  WritePlotAxes(axes, rotation, o);
  // One polyline per clip.
  for (std::size_t i = 0; i < series.size(); ++i) {
    WritePlotSeries(series[i], i, axes, o);
  }
  o << "</svg>\n";
  return o.str();
}

// The command line `gestyle view` reads.
options::Command ViewCommand() {
  return options::Command(
      "gestyle view",
      "gestyle view A.bvh B.bvh [C.bvh ...] -o view.html [--labels a,b,c] "
      "[--plot plot.svg]\n"
      "       gestyle view CONTENT.bvh [RESULT.bvh ...] --style S.bvh "
      "[--style S2.bvh ...] -o view.html\n"
      "       [--rig auto|NAME|FILE.json] [--units auto|cm|m] [--up auto|y|z]",
      // The rig options are the positional motions'; a style clip's rig is
      // always detected.
      WithRigOptions(
          {{.name = "out",
            .value_name = "view.html",
            .help = "output HTML page",
            .short_name = 'o'},
           {.name = "labels",
            .value_name = "a,b,c",
            .help =
                "comma-separated label per positional motion; an empty one "
                "keeps its default (the file name, or with --style: \"bye "
                "normal\" for dataset-1_bye_normal_001.bvh, and \"CONTENT x "
                "STYLE style\" for a result)"},
           {.name = "style",
            .value_name = "S.bvh",
            .help =
                "a style clip to show too; then the first motion is the "
                "content input and the others its stylized results: one per "
                "--style in the same order, or all with the one --style",
            .repeatable = true},
           {.name = "style-labels",
            .value_name = "a,b",
            .help = "comma-separated label per --style",
            .default_value =
                "the style of a dataset-1_CONTENT_STYLE_ID.bvh name, "
                "else the file name"},
           {.name = "plot",
            .value_name = "plot.svg",
            .help =
                "also write an SVG plot of pose distance from the first pose"},
           {.name = "plot-metric",
            .value_name = "M",
            .help = "position (mean joint distance, the paper's Figure 1) or "
                    "rotation (mean joint angle)",
            .default_value = "position"},
           {.name = "viewer-dir",
            .value_name = "DIR",
            .help = "directory holding the built gestyle-viewer.html",
            .default_value = "this build's, then the installed one"}},
          "the positional motions' (content and results)"),
      "BVH ...");
}

// The argument counts checked before anything is read: the motions, one
// result per --style, what fits side by side, and an output.
absl::Status CheckViewArguments(const options::Values& args) {
  const std::vector<std::string>& positional = args.positional();
  const std::vector<std::string> style_files = args.GetAll("style");
  if (positional.empty()) {
    return absl::InvalidArgumentError(
        style_files.empty() ? "expected BVH files to show"
                            : "expected the content BVH (and its stylized "
                              "results) before or after --style");
  }
  const std::size_t results = style_files.empty() ? 0 : positional.size() - 1;
  if (results > 0 && style_files.size() > 1 && results != style_files.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        results, " stylized results for ", style_files.size(),
        " --style clips: give one result per --style, in the same order, "
        "or a single --style for all of them"));
  }
  if (static_cast<int>(positional.size() + style_files.size()) > kMaxMotions) {
    return absl::InvalidArgumentError(absl::StrCat(
        positional.size() + style_files.size(), " motions given; at most ",
        kMaxMotions, " fit side by side"));
  }
  if (!OutputPath(args) && !args.Get("plot")) {
    return absl::InvalidArgumentError(
        "expected -o OUT.html and/or --plot OUT.svg");
  }
  return absl::OkStatus();
}

// The motions to show with their roles and labels, in this order: the
// positional motions, then the style clips. A usage error when --labels or
// --style-labels has the wrong count.
absl::StatusOr<std::vector<Shown>> ShownMotions(const options::Values& args) {
  const std::vector<std::string>& positional = args.positional();
  const std::vector<std::string> style_files = args.GetAll("style");
  std::vector<std::string> labels, style_labels;
  if (std::optional<std::string> l = args.Get("labels")) {
    labels = absl::StrSplit(*l, ',');
    if (labels.size() != positional.size()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--labels has ", labels.size(), " labels for ",
                       positional.size(), " motions"));
    }
  }
  if (std::optional<std::string> l = args.Get("style-labels")) {
    style_labels = absl::StrSplit(*l, ',');
    if (style_labels.size() != style_files.size()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--style-labels has ", style_labels.size(),
                       " labels for ", style_files.size(), " --style"));
    }
  }
  labels.resize(positional.size());
  style_labels.resize(style_files.size());
  for (std::size_t i = 0; i < style_files.size(); ++i) {
    if (style_labels[i].empty()) {
      style_labels[i] = DefaultLabel(style_files[i], Role::kStyle);
    }
  }
  std::vector<Shown> shown;
  for (std::size_t i = 0; i < positional.size(); ++i) {
    const Role role = style_files.empty() ? Role::kNone
                      : i == 0            ? Role::kContent
                                          : Role::kResult;
    Shown s{positional[i], role, labels[i], ""};
    if (role == Role::kResult) {
      s.style = style_labels[style_files.size() == 1 ? 0 : i - 1];
    }
    if (s.label.empty()) {
      s.label = role == Role::kResult ? absl::StrCat(shown[0].label, " \u00d7 ",
                                                     s.style, " style")
                                      : DefaultLabel(s.file, role);
    }
    shown.push_back(std::move(s));
  }
  for (std::size_t i = 0; i < style_files.size(); ++i) {
    shown.push_back({style_files[i], Role::kStyle, style_labels[i], ""});
  }
  return shown;
}

// Every motion shown, read (each one core reads, before anything is
// written), and in centimetres and Y up as its rig says it is not. A rig
// asked for must fit; one that is only detected may not (the motion is then
// shown as it is, and its rig is empty).
absl::Status ReadShown(const options::Values& args,
                       const motion::RigOptions& rig_options,
                       const std::vector<Shown>& shown,
                       std::vector<motion::Motion>* motions,
                       std::vector<std::optional<motion::RigInfo>>* rigs) {
  for (const Shown& s : shown) {
    const std::string& file = s.file;
    absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(file);
    if (!m.ok()) {
      const std::string msg(m.status().message());
      return absl::Status(
          m.status().code(),
          absl::StrContains(msg, file) ? msg : absl::StrCat(file, ": ", msg));
    }
    motions->push_back(*std::move(m));
  }
  rigs->resize(motions->size());
  for (std::size_t i = 0; i < motions->size(); ++i) {
    const bool style = shown[i].role == Role::kStyle;
    absl::StatusOr<motion::RigInfo> rig = motion::DescribeRig(
        (*motions)[i].skeleton, style ? motion::RigOptions() : rig_options);
    if (!rig.ok()) {
      if (!style && HasRigOptions(args)) {
        return absl::Status(
            rig.status().code(),
            absl::StrCat(shown[i].file, ": ", rig.status().message()));
      }
      continue;
    }
    ToViewerWorld(*rig, &(*motions)[i]);
    (*rigs)[i] = *std::move(rig);
  }
  return absl::OkStatus();
}

// The viewer page with the motions in it, written to `out`.
absl::Status WritePage(
    const options::Values& args, const std::string& out,
    const std::vector<Shown>& shown, const std::vector<motion::Motion>& motions,
    const std::vector<std::optional<motion::RigInfo>>& rigs) {
  fs::path bundle_path;
  absl::StatusOr<std::string> bundle = LoadBundle(args, &bundle_path);
  if (!bundle.ok()) return bundle.status();
  // The page carries the motions as core wrote them back from what it
  // read: canonical text (upper-case keywords, one frame per line) that
  // three.js's BVHLoader reads the same way core did.
  nlohmann::json list = nlohmann::json::array();
  std::size_t total = bundle->size();
  for (std::size_t i = 0; i < motions.size(); ++i) {
    if (absl::Status s = motion::CheckWritable(motions[i]); !s.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(shown[i].file, ": cannot be shown: ", s.message()));
    }
    std::string text = motion::WriteBvh(motions[i]);
    total += text.size();
    if (total > kMaxPageBytes) {
      return absl::ResourceExhaustedError(
          absl::StrCat("the page would exceed ", kMaxPageBytes >> 20,
                       " MiB of motion text at ", shown[i].file,
                       "; view fewer or shorter clips"));
    }
    nlohmann::json entry = {
        {"name", shown[i].label},
        {"file", fs::path(shown[i].file).filename().string()},
        {"bvh", std::move(text)}};
    if (shown[i].role != Role::kNone) entry["role"] = RoleName(shown[i].role);
    if (shown[i].role == Role::kResult) entry["style"] = shown[i].style;
    if (rigs[i]) {
      // The file's own rig; the BVH above is in centimetres, Y up.
      entry["rig"] = {{"profile", rigs[i]->binding.profile},
                      {"units", std::string(motion::UnitsName(rigs[i]->units))},
                      {"up", std::string(motion::UpAxisName(rigs[i]->up))}};
      // The joint playing each model joint, as an index into the BVH's
      // joints in their order (ROOT and JOINT lines; -1 for an optional
      // joint the rig lacks): the page finds the hands, arms and hips by
      // these rather than by their names.
      nlohmann::json joints = nlohmann::json::object();
      const std::array<std::string_view, motion::kModelJoints> names =
          motion::ModelJointNames();
      for (int k = 0; k < motion::kModelJoints; ++k) {
        joints[std::string(names[k])] = rigs[i]->binding.joint[k];
      }
      entry["joints"] = std::move(joints);
    }
    list.push_back(std::move(entry));
  }
  const nlohmann::json data = {{"generator", "gestyle view"},
                               {"motions", std::move(list)}};
  std::string page = *std::move(bundle);
  page.replace(page.find(kMarker), std::strlen(kMarker),
               absl::StrCat("<script type=\"application/json\" "
                            "id=\"gestyle-motions\">",
                            JsonForScript(data), "</script>"));
  if (absl::Status s = WriteTextFile(out, page); !s.ok()) return s;
  std::printf("wrote %s: %zu motions (%s), %.1f MiB, viewer from %s\n",
              out.c_str(), motions.size(),
              absl::StrJoin(shown, ", ",
                            [](std::string* o, const Shown& s) {
                              o->append(RoleLabel(s));
                            })
                  .c_str(),
              page.size() / 1048576.0, bundle_path.string().c_str());
  return absl::OkStatus();
}

// The SVG plot of each motion's pose distance from its first pose, written
// to `plot`.
absl::Status WritePlot(const std::string& plot, bool rotation,
                       const std::vector<Shown>& shown,
                       const std::vector<motion::Motion>& motions) {
  std::vector<Series> series;
  int jmin = motions[0].num_joints(), jmax = jmin;
  for (std::size_t i = 0; i < motions.size(); ++i) {
    absl::StatusOr<std::vector<double>> d = motion::DistanceFromFirstPose(
        motions[i], rotation ? motion::PoseDistanceKind::kJointRotation
                             : motion::PoseDistanceKind::kJointPosition);
    if (!d.ok()) {
      return absl::Status(
          d.status().code(),
          absl::StrCat(shown[i].file, ": ", d.status().message()));
    }
    // Degrees for angles; metres for the data's centimetres.
    const double scale = rotation ? 180.0 / std::numbers::pi : 0.01;
    for (double& v : *d) v *= scale;
    series.push_back({RoleLabel(shown[i]), motions[i].fps, *std::move(d)});
    jmin = std::min(jmin, motions[i].num_joints());
    jmax = std::max(jmax, motions[i].num_joints());
  }
  if (absl::Status s =
          WriteTextFile(plot, PlotSvg(series, rotation, jmin, jmax));
      !s.ok()) {
    return s;
  }
  std::printf(
      "wrote %s: pose distance from the first pose (%s) of %zu "
      "clips\n",
      plot.c_str(),
      rotation ? "mean joint angle" : "mean joint position distance",
      series.size());
  return absl::OkStatus();
}

}  // namespace

int RunView(int argc, char** argv) {
  const options::Command usage = ViewCommand();
  const absl::StatusOr<options::Values> args = usage.ParseArgv(argc, argv);
  if (std::optional<int> done = usage.ExitEarly(args)) return *done;
  if (absl::Status s = CheckViewArguments(*args); !s.ok()) {
    return UsageError(s, usage);
  }
  std::optional<std::string> out = OutputPath(*args);
  const std::optional<std::string> plot = args->Get("plot");
  bool rig_usage_error = false;
  const absl::StatusOr<motion::RigOptions> rig_options =
      RigOptionsFromArgs(*args, &rig_usage_error);
  if (!rig_options.ok()) {
    return rig_usage_error ? UsageError(rig_options.status(), usage)
                           : Fail(rig_options.status());
  }
  const std::string metric = args->GetOr("plot-metric", "position");
  if (metric != "position" && metric != "rotation") {
    return UsageError(absl::InvalidArgumentError(
                          absl::StrCat("option --plot-metric: '", metric,
                                       "' is neither position nor rotation")),
                      usage);
  }
  absl::StatusOr<std::vector<Shown>> shown = ShownMotions(*args);
  if (!shown.ok()) return UsageError(shown.status(), usage);
  std::vector<motion::Motion> motions;
  std::vector<std::optional<motion::RigInfo>> rigs;
  if (absl::Status s = ReadShown(*args, *rig_options, *shown, &motions, &rigs);
      !s.ok()) {
    return Fail(s);
  }
  if (out) {
    if (absl::Status s = WritePage(*args, *out, *shown, motions, rigs);
        !s.ok()) {
      return Fail(s);
    }
  }
  if (plot) {
    if (absl::Status s =
            WritePlot(*plot, metric == "rotation", *shown, motions);
        !s.ok()) {
      return Fail(s);
    }
  }
  return 0;
}

}  // namespace gestyle::cli
