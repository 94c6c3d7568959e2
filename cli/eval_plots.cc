// `gestyle eval --svg` and `--sweep-svg`: the plots.
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "common.h"
#include "eval_common.h"
#include "eval_report.h"
#include "gestyle/eval/metrics.h"
#include "gestyle/eval/protocol.h"
#include "gestyle/eval/quality.h"
#include "gestyle/eval/style_judge.h"

namespace gestyle::cli {
namespace {

// One colour per method, in the order the methods are given.
constexpr const char* kColors[] = {"#d62728", "#1f77b4", "#2ca02c", "#ff7f0e"};

// The document's opening tag, on a white background.
std::string SvgHeader(double width, double height) {
  return absl::StrFormat(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%.0f\" "
      "height=\"%.0f\" viewBox=\"0 0 %.0f %.0f\" font-family=\"sans-serif\" "
      "font-size=\"11\">\n<rect width=\"100%%\" height=\"100%%\" "
      "fill=\"white\"/>\n",
      width, height, width, height);
}

// A horizontal grid line across [left, right] at height `y`, labelled `v`
// at its left end.
void AppendGridLine(double left, double right, double y, double v,
                    std::string* svg) {
  absl::StrAppend(
      svg, absl::StrFormat("<line x1=\"%.0f\" y1=\"%.1f\" x2=\"%.0f\" "
                           "y2=\"%.1f\" stroke=\"#ddd\"/><text x=\"%.0f\" "
                           "y=\"%.1f\" text-anchor=\"end\">%.3g</text>\n",
                           left, y, right, y, left - 6, y + 4, v));
}

// The bar chart's geometry (ReportSvg).
constexpr double kBar = 14, kGap = 12, kLeft = 70, kRight = 20,
                 kPanelHeight = 260, kPlotTop = 50, kPlotHeight = 160;

// One target style's group of bars in a panel whose plot ends at `bottom`:
// a bar per method (or "n/a"), and the style's name under them.
void AppendStyleBars(const std::string& style,
                     const std::vector<std::optional<double>>& values,
                     const std::vector<stylize::Method>& methods, double x0,
                     double bottom, double scale_max, std::string* svg) {
  for (size_t k = 0; k < methods.size(); ++k) {
    const double x = x0 + k * kBar;
    if (!values[k]) {
      absl::StrAppend(svg,
                      absl::StrFormat("<text x=\"%.1f\" y=\"%.0f\" "
                                      "font-size=\"8\" transform=\"rotate(-90 "
                                      "%.1f %.0f)\">n/a</text>\n",
                                      x + 10, bottom - 4, x + 10, bottom - 4));
      continue;
    }
    const double h = kPlotHeight * *values[k] / scale_max;
    absl::StrAppend(
        svg, absl::StrFormat(
                 "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.0f\" height=\"%.1f\" "
                 "fill=\"%s\"><title>%s %s: %.4g</title></rect>\n",
                 x, bottom - h, kBar - 2, h, kColors[k % 4], XmlEscape(style),
                 Str(MethodName(methods[k])), *values[k]));
  }
  const double cx = x0 + methods.size() * kBar / 2;
  absl::StrAppend(
      svg, absl::StrFormat("<text x=\"%.1f\" y=\"%.0f\" "
                           "text-anchor=\"end\" transform=\"rotate(-40 "
                           "%.1f %.0f)\">%s</text>\n",
                           cx, bottom + 14, cx, bottom + 14, XmlEscape(style)));
}

// One protocol's panel of ReportSvg, its plot starting at `top`.
void AppendProtocolPanel(const eval::ProtocolReport& p,
                         const std::vector<stylize::Method>& methods,
                         double top, double width, std::string* svg) {
  const double group = methods.size() * kBar + kGap;
  const std::vector<std::string> styles = TargetStyles(p);
  std::vector<std::vector<std::optional<double>>> values;
  double max_value = 0;
  for (const std::string& style : styles) {
    std::vector<std::optional<double>> row;
    for (const eval::MethodTable& t :
         eval::AggregateMethods(PairsOfStyle(p, style), methods)) {
      row.push_back(t.style.mean);
      if (t.style.mean) max_value = std::max(max_value, *t.style.mean);
    }
    values.push_back(row);
  }
  const double scale_max = max_value > 0 ? max_value * 1.1 : 1.0;
  absl::StrAppend(
      svg, absl::StrFormat(
               "<text x=\"%.0f\" y=\"%.0f\" font-size=\"13\">%s-scenario "
               "(%d pairs)</text>\n",
               kLeft, top - 14, Str(eval::ProtocolName(p.protocol)),
               static_cast<int>(p.pairs.size())));
  const double bottom = top + kPlotHeight;
  const double right = width - kRight;
  for (int tick = 0; tick <= 4; ++tick) {
    AppendGridLine(kLeft, right, bottom - kPlotHeight * tick / 4,
                   scale_max * tick / 4, svg);
  }
  absl::StrAppend(svg,
                  absl::StrFormat("<line x1=\"%.0f\" y1=\"%.0f\" x2=\"%.0f\" "
                                  "y2=\"%.0f\" stroke=\"black\"/>\n",
                                  kLeft, bottom, right, bottom));
  for (size_t si = 0; si < styles.size(); ++si) {
    AppendStyleBars(styles[si], values[si], methods, kLeft + kGap + si * group,
                    bottom, scale_max, svg);
  }
  if (styles.empty()) {
    absl::StrAppend(svg, absl::StrFormat("<text x=\"%.0f\" y=\"%.0f\">no "
                                         "pairs</text>\n",
                                         kLeft + 10, top + kPlotHeight / 2));
  }
}

// The sweep plot's geometry (SweepSvg).
constexpr double kSweepWidth = 760, kSweepHeight = 420, kSweepLeft = 70,
                 kSweepRight = 180, kSweepTop = 50, kSweepBottom = 50;
constexpr double kSweepPlotW = kSweepWidth - kSweepLeft - kSweepRight,
                 kSweepPlotH = kSweepHeight - kSweepTop - kSweepBottom;

// The sweep plot's axes: reference error [lo, hi] up, strength [s_lo, s_hi]
// across.
struct SweepAxes {
  double lo = 0, hi = 1, s_lo = 0, s_hi = 1;
  double x(double s) const {
    return kSweepLeft + kSweepPlotW * (s - s_lo) / (s_hi - s_lo);
  }
  double y(double v) const {
    return kSweepTop + kSweepPlotH * (hi - v) / (hi - lo);
  }
};

// Axes that hold every row's mean reference error (padded by a tenth) and
// every strength swept, with 0 and 1.
SweepAxes FitSweepAxes(const eval::EvalReport& report) {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const eval::RowTable& t : report.library->rows) {
    if (!t.reference.mean) continue;
    lo = std::min(lo, *t.reference.mean);
    hi = std::max(hi, *t.reference.mean);
  }
  if (!std::isfinite(lo)) lo = 0, hi = 1;
  const double pad = std::max(1e-6, 0.1 * (hi - lo));
  SweepAxes axes;
  axes.lo = std::max(0.0, lo - pad);
  axes.hi = hi + pad;
  if (!report.strengths.empty()) {
    axes.s_lo = std::min<double>(
        0.0,
        *std::min_element(report.strengths.begin(), report.strengths.end()));
    axes.s_hi =
        std::max(1.0, static_cast<double>(*std::max_element(
                          report.strengths.begin(), report.strengths.end())));
  }
  return axes;
}

// The sweep plot's title, ticks and frame.
void AppendSweepFrame(const eval::EvalReport& report, const Source& source,
                      const SweepAxes& axes, std::string* svg) {
  absl::StrAppend(
      svg,
      absl::StrFormat(
          "<text x=\"%.0f\" y=\"22\" font-size=\"12\">Reference error (mean, "
          "m) vs strength - leave-one-content-out, %d pairs, model %s, "
          "definition %s</text>\n",
          kSweepLeft, static_cast<int>(report.library->pairs.size()),
          XmlEscape(source.model),
          Str(eval::DefinitionName(report.definition))));
  for (int tick = 0; tick <= 4; ++tick) {
    const double v = axes.lo + (axes.hi - axes.lo) * tick / 4;
    AppendGridLine(kSweepLeft, kSweepLeft + kSweepPlotW, axes.y(v), v, svg);
  }
  for (int tick = 0; tick <= 4; ++tick) {
    const double s = axes.s_lo + (axes.s_hi - axes.s_lo) * tick / 4;
    absl::StrAppend(
        svg, absl::StrFormat("<text x=\"%.1f\" y=\"%.0f\" "
                             "text-anchor=\"middle\">%.2g</text>\n",
                             axes.x(s), kSweepTop + kSweepPlotH + 16, s));
  }
  absl::StrAppend(
      svg, absl::StrFormat(
               "<rect x=\"%.0f\" y=\"%.0f\" width=\"%.0f\" height=\"%.0f\" "
               "fill=\"none\" stroke=\"black\"/>\n<text x=\"%.0f\" y=\"%.0f\" "
               "text-anchor=\"middle\">strength</text>\n",
               kSweepLeft, kSweepTop, kSweepPlotW, kSweepPlotH,
               kSweepLeft + kSweepPlotW / 2, kSweepHeight - 12));
}

// The sweep plot's legend, one entry below the other.
class SweepLegend {
 public:
  explicit SweepLegend(std::string* svg) : svg_(svg) {}
  void Add(const std::string& color, const std::string& dash,
           const std::string& label) {
    absl::StrAppend(
        svg_, absl::StrFormat(
                  "<line x1=\"%.0f\" y1=\"%.0f\" x2=\"%.0f\" y2=\"%.0f\" "
                  "stroke=\"%s\" stroke-width=\"2\" stroke-dasharray=\"%s\"/>"
                  "<text x=\"%.0f\" y=\"%.0f\">%s</text>\n",
                  kSweepLeft + kSweepPlotW + 10, y_,
                  kSweepLeft + kSweepPlotW + 34, y_, color, dash,
                  kSweepLeft + kSweepPlotW + 40, y_ + 4, XmlEscape(label)));
    y_ += 18;
  }

 private:
  std::string* svg_;
  double y_ = kSweepTop + 10;
};

// Method `k`'s line through its mean reference error at each strength, with
// a dot per strength.
void AppendMethodLine(const eval::EvalReport& report,
                      const std::vector<stylize::Method>& methods, size_t k,
                      const SweepAxes& axes, std::string* svg) {
  std::string points;
  std::string dots;
  for (float s : report.strengths) {
    for (const eval::RowTable& t : report.library->rows) {
      if (!(t.row == eval::RowId{eval::RowKind::kMethod, methods[k], s}) ||
          !t.reference.mean) {
        continue;
      }
      const double y = axes.y(*t.reference.mean);
      absl::StrAppend(&points, absl::StrFormat("%.1f,%.1f ", axes.x(s), y));
      absl::StrAppend(
          &dots,
          absl::StrFormat("<circle cx=\"%.1f\" cy=\"%.1f\" r=\"3\" fill=\"%s\">"
                          "<title>%s s=%g: %.4g</title></circle>\n",
                          axes.x(s), y, kColors[k % 4],
                          Str(MethodName(methods[k])), s, *t.reference.mean));
    }
  }
  if (!points.empty()) {
    absl::StrAppend(svg,
                    absl::StrFormat("<polyline points=\"%s\" fill=\"none\" "
                                    "stroke=\"%s\" stroke-width=\"2\"/>\n",
                                    points, kColors[k % 4]),
                    dots);
  }
}

}  // namespace

// Grouped bars: one panel per protocol, one group per target style, one bar
// per method, height = mean style error over that style's pairs. Styles
// without a defined error show "n/a" instead of a bar.
std::string ReportSvg(const eval::EvalReport& report, const Source& source,
                      const std::vector<stylize::Method>& methods) {
  size_t max_styles = 1;
  for (const eval::ProtocolReport& p : report.protocols) {
    max_styles = std::max(max_styles, TargetStyles(p).size());
  }
  const double group = methods.size() * kBar + kGap;
  const double width =
      std::max(760.0, kLeft + kRight + max_styles * group + kGap);
  const double height = 80 + report.protocols.size() * kPanelHeight;
  std::string svg = SvgHeader(width, height);
  absl::StrAppend(
      &svg, absl::StrFormat(
                "<text x=\"%.0f\" y=\"22\" font-size=\"12\">Style error "
                "(mean) per target style and method - model %s, "
                "definition %s, trim %d</text>\n",
                kLeft, XmlEscape(source.model),
                Str(eval::DefinitionName(report.definition)), report.trim));
  for (size_t k = 0; k < methods.size(); ++k) {
    const double x = kLeft + k * 110;
    absl::StrAppend(
        &svg,
        absl::StrFormat("<rect x=\"%.0f\" y=\"30\" width=\"10\" height=\"10\" "
                        "fill=\"%s\"/><text x=\"%.0f\" y=\"39\">%s</text>\n",
                        x, kColors[k % 4], x + 14,
                        XmlEscape(MethodLabel(methods[k]))));
  }
  for (size_t pi = 0; pi < report.protocols.size(); ++pi) {
    AppendProtocolPanel(report.protocols[pi], methods,
                        40 + pi * kPanelHeight + kPlotTop, width, &svg);
  }
  absl::StrAppend(&svg, "</svg>\n");
  return svg;
}

// Mean reference error against strength, one line per method, with the
// unchanged content and the auto-encoder reconstruction as horizontal
// lines: where a method's line runs below the content's, stylizing brought
// the result nearer the real performance than not stylizing.
std::string SweepSvg(const eval::EvalReport& report, const Source& source,
                     const std::vector<stylize::Method>& methods) {
  std::optional<double> content, reconstruction;
  for (const eval::RowTable& t : report.library->rows) {
    if (t.row.kind == eval::RowKind::kContent) content = t.reference.mean;
    if (t.row.kind == eval::RowKind::kReconstruction) {
      reconstruction = t.reference.mean;
    }
  }
  const SweepAxes axes = FitSweepAxes(report);
  std::string svg = SvgHeader(kSweepWidth, kSweepHeight);
  AppendSweepFrame(report, source, axes, &svg);
  SweepLegend legend(&svg);
  auto hline = [&](const std::optional<double>& v, const char* color,
                   const char* dash, const std::string& label) {
    if (!v) return;
    absl::StrAppend(
        &svg, absl::StrFormat(
                  "<line x1=\"%.0f\" y1=\"%.1f\" x2=\"%.0f\" y2=\"%.1f\" "
                  "stroke=\"%s\" stroke-width=\"1.5\" "
                  "stroke-dasharray=\"%s\"><title>%s: %.4g</title></line>\n",
                  kSweepLeft, axes.y(*v), kSweepLeft + kSweepPlotW, axes.y(*v),
                  color, dash, XmlEscape(label), *v));
    legend.Add(color, dash, label);
  };
  hline(content, "black", "6 4", "content (unchanged)");
  hline(reconstruction, "#888", "2 3", "auto-encoder reconstruction");
  for (size_t k = 0; k < methods.size(); ++k) {
    AppendMethodLine(report, methods, k, axes, &svg);
    legend.Add(kColors[k % 4], "none", MethodLabel(methods[k]));
  }
  absl::StrAppend(&svg, "</svg>\n");
  return svg;
}

}  // namespace gestyle::cli
