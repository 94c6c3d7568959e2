// `gestyle eval --markdown`: the tables, with the counts behind every
// figure.
#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "eval_common.h"
#include "eval_report.h"
#include "gestyle/eval/metrics.h"
#include "gestyle/eval/protocol.h"
#include "gestyle/eval/quality.h"
#include "gestyle/eval/style_judge.h"

namespace gestyle::cli {
namespace {

std::string Counts(const eval::Aggregate& a) {
  return absl::StrCat(a.pairs, "/", a.pairs_w25);
}

std::string SixFigures(const eval::Aggregate& content,
                       const eval::Aggregate& style) {
  return absl::StrCat(Figure(content.mean), " | ", Figure(content.worst), " | ",
                      Figure(content.w25), " | ", Figure(style.mean), " | ",
                      Figure(style.worst), " | ", Figure(style.w25));
}

// The motion-quality table's legend and header; its first column is `what`.
std::string QualityHeader(absl::string_view what) {
  return absl::StrCat(
      "\nMotion quality (means over pairs), at ", eval::kMetricFps,
      " fps: *rotation step* = p99 over frames of the largest local-rotation "
      "change of a model joint between consecutive frames (degrees); *foot "
      "skate* = horizontal speed of each foot joint (ankle, toe) while it is "
      "in contact, within ",
      absl::StrFormat("%g", eval::kContactHeightCm), " cm of its own ",
      absl::StrFormat("%g", 100 * eval::kContactPercentile),
      "th-percentile height, averaged over the joints (cm/s); *pops* = the "
      "rotation step over the content's (x); *contact L / R* = share of "
      "frames each foot has a joint in contact; *penetration* = depth of the "
      "lowest foot joint "
      "below the content's lowest foot joint at the worst frame (cm), mean "
      "and worst over pairs.\n\n"
      "| ",
      what,
      " | rotation step p99 (deg) | pops (x content) | foot skate "
      "(cm/s) | contact L / R | penetration mean / max (cm) |\n"
      "|---|---|---|---|---|---|\n");
}

// One row of that table; penetration "n/a" without a content to compare
// with (the real takes).
std::string QualityRow(absl::string_view name, const eval::QualityTotals& q) {
  const std::string penetration =
      q.penetration_cm || q.penetration_max_cm
          ? absl::StrCat(Figure(q.penetration_cm), " / ",
                         Figure(q.penetration_max_cm))
          : "n/a";
  return absl::StrCat(
      "| ", name, " | ", Figure(q.rotation_step_p99_deg), " | ",
      Figure(q.rotation_step_ratio), " | ", Figure(q.foot_skate_cm_per_s),
      " | ", Figure(q.contact_share_left), " / ", Figure(q.contact_share_right),
      " | ", penetration, " |\n");
}

// Tables 2/3: the six figures per method, with the counts behind them.
std::string MethodRows(const std::vector<eval::MethodTable>& tables) {
  std::string md =
      "| Method | E_content mean | worst | w25% | E_style mean | worst | "
      "w25% | pairs | n content | n style | windows |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const eval::MethodTable& t : tables) {
    absl::StrAppend(&md, "| ", MethodLabel(t.method), " | ",
                    SixFigures(t.content, t.style), " | ", t.pairs, " | ",
                    Counts(t.content), " | ", Counts(t.style), " | ",
                    t.result_windows, " |\n");
  }
  return md;
}

// Issue 12: what the swap attends, to tell copying by position from
// style matching. Empty without a soft or hard swap.
std::string CopyingMarkdown(const std::vector<eval::CopyingTable>& tables,
                            const std::string& scope) {
  if (tables.empty()) return "";
  std::string md = absl::StrCat(
      "\nCopying diagnostics (", scope,
      "; means over pairs, swap weights at full lookahead, whatever the "
      "strength): *same-position mass* = weight on bank tokens whose "
      "position in their own clip is within +-1 of the content token's, "
      "against *chance* (uniform weights); *effective bank* = exp(entropy) "
      "of a content token's weights, against the *bank* size (tokens); "
      "*top clip* = share of all weight on the most-attended clip, against "
      "its share of the bank.\n\n"
      "| Method | pairs | bank (tokens) | same-position mass | chance | x "
      "chance | effective bank | top clip | chance |\n"
      "|---|---|---|---|---|---|---|---|---|\n");
  for (const eval::CopyingTable& t : tables) {
    absl::StrAppend(&md, "| ", MethodLabel(t.method), " | ", t.pairs, " | ",
                    Figure(t.bank_tokens), " | ", Figure(t.same_position_mass),
                    " | ", Figure(t.same_position_chance), " | ",
                    Figure(t.same_position_chance > 0
                               ? std::optional<double>(t.same_position_mass /
                                                       t.same_position_chance)
                               : std::nullopt),
                    " | ", Figure(t.effective_bank_size), " | ",
                    Figure(t.top_clip_share), " | ", Figure(t.top_clip_chance),
                    " |\n");
  }
  return md;
}

// "100 % (108/108)", or "n/a" when nothing was judged.
std::string RecognitionCell(const eval::Recognition& r) {
  if (r.judged == 0) return "n/a";
  return absl::StrFormat("%.0f %% (%d/%d)", 100.0 * *r.Fraction(), r.recognised,
                         r.judged);
}

// "4/4 · 3/4" (full · dynamics-only), or "n/a".
std::string StyleCell(const eval::JudgeRowTable& t, const std::string& style) {
  auto one = [&](const eval::RecognitionTable& table) {
    auto it = table.by_style.find(style);
    if (it == table.by_style.end() || it->second.judged == 0) {
      return std::string("n/a");
    }
    return absl::StrCat(it->second.recognised, "/", it->second.judged);
  };
  return absl::StrCat(one(t.full), " · ", one(t.dynamics));
}

std::string TopPredictionCell(const eval::RecognitionTable& t, int judged) {
  if (t.top_prediction.empty()) return "n/a";
  return absl::StrCat(t.top_prediction, " ", t.top_prediction_count, "/",
                      judged);
}

std::string JudgeMarkdown(const eval::JudgeReport& judge) {
  std::string md;
  const std::string chance =
      judge.styles.empty()
          ? std::string("n/a")
          : absl::StrFormat("1/%d = %.0f %%", judge.styles.size(),
                            100.0 / judge.styles.size());
  std::vector<std::string> held_out, seen;
  for (const std::string& style : judge.styles) {
    (std::find(judge.held_out_styles.begin(), judge.held_out_styles.end(),
               style) != judge.held_out_styles.end()
         ? held_out
         : seen)
        .push_back(style);
  }
  absl::StrAppend(
      &md,
      "\n## Style recognition (leave-one-content-out judge)\n\n"
      "A classifier fitted on real takes only recognises the style of each "
      "motion: shrinkage LDA on features of the upper body's joint rotations "
      "in the body frame (posture: mean and spread of each joint's axes; "
      "dynamics: angular speed and acceleration), free of bone lengths "
      "(eval/include/gestyle/eval/style_judge.h). A motion of content X is "
      "judged by the classifier fitted on the real takes of every other "
      "content, in every style but normal (",
      judge.takes,
      " takes in all; classes: ", absl::StrJoin(judge.styles, ", "),
      "; chance ", chance,
      "). *Full*: posture and dynamics; *dynamics*: dynamics only, which a "
      "constant posture offset cannot fool. *Seen* / *held out*: target "
      "styles the model was trained on / held out of its training (",
      held_out.empty() ? std::string("none of these styles")
                       : absl::StrJoin(held_out, ", "),
      "). The real takes (each counted once) are the ceiling, the unchanged "
      "content the floor. *Most frequent prediction*: the style the full "
      "judge gives most often over the row, whatever the target.\n\n"
      "| Row | full | dynamics | full, seen | full, held out | dynamics, "
      "seen | dynamics, held out | most frequent prediction |\n"
      "|---|---|---|---|---|---|---|---|\n");
  for (const eval::JudgeRowTable& t : judge.rows) {
    absl::StrAppend(&md, "| ", t.name, " | ", RecognitionCell(t.full.overall),
                    " | ", RecognitionCell(t.dynamics.overall), " | ",
                    RecognitionCell(t.full.seen), " | ",
                    RecognitionCell(t.full.held_out), " | ",
                    RecognitionCell(t.dynamics.seen), " | ",
                    RecognitionCell(t.dynamics.held_out), " | ",
                    TopPredictionCell(t.full, t.judged), " |\n");
  }
  int unjudged = 0;
  for (const eval::JudgeRowTable& t : judge.rows) {
    unjudged += t.motions - t.judged;
  }
  if (unjudged > 0) {
    absl::StrAppend(&md, "\n", unjudged,
                    " motion(s) not judged: their content's classifier "
                    "could not be fitted or lacks their target style.\n");
  }
  for (const eval::JudgedContent& c : judge.contents) {
    if (!c.error.empty()) {
      absl::StrAppend(&md, "\nContent ", c.content, ": ", c.error, "\n");
    }
  }
  if (!judge.rows.empty() && !judge.styles.empty()) {
    absl::StrAppend(&md,
                    "\nRecognised per target style (full · dynamics; "
                    "recognised/judged).\n\n| Style |");
    for (const eval::JudgeRowTable& t : judge.rows) {
      absl::StrAppend(&md, " ", t.name, " |");
    }
    absl::StrAppend(&md, "\n|---|");
    for (size_t k = 0; k < judge.rows.size(); ++k) absl::StrAppend(&md, "---|");
    absl::StrAppend(&md, "\n");
    for (const std::vector<std::string>* group : {&seen, &held_out}) {
      for (const std::string& style : *group) {
        absl::StrAppend(&md, "| ", style,
                        group == &held_out ? " (held out)" : "", " |");
        for (const eval::JudgeRowTable& t : judge.rows) {
          absl::StrAppend(&md, " ", StyleCell(t, style), " |");
        }
        absl::StrAppend(&md, "\n");
      }
    }
  }
  return md;
}

std::string LibraryMarkdown(const eval::LibraryReport& library,
                            const std::vector<stylize::Method>& methods,
                            const std::vector<float>& strengths) {
  std::string md;
  size_t library_clips = 0, references = 0;
  for (const eval::LibraryPairReport& p : library.pairs) {
    library_clips += p.library.size();
    references += p.references.size();
  }
  absl::StrAppend(
      &md, "\n## Ground truth, leave-one-content-out style library (",
      library.pairs.size(),
      " pairs)\n\nEach pair is a `normal` content clip and a target style; "
      "the style is the library of every clip of that style of another "
      "content (",
      Figure(library.pairs.empty()
                 ? std::optional<double>()
                 : std::optional<double>(static_cast<double>(library_clips) /
                                         library.pairs.size())),
      " clips on average), and the judge is the real performance of the "
      "content in that style (",
      references,
      " (pair, take) combinations). *Reference*: the hands' DTW error against "
      "the real performance (m); *style vs real*: the style error with the "
      "real performance in the style role; *n* = (pair, take) combinations "
      "that define mean and worst / w25.\n\n"
      "| Row | reference mean | worst | w25% | style vs real mean | worst | "
      "w25% | n reference | n style |\n"
      "|---|---|---|---|---|---|---|---|---|\n");
  for (const eval::RowTable& t : library.rows) {
    absl::StrAppend(&md, "| ", eval::RowName(t.row), " | ",
                    SixFigures(t.reference, t.style), " | ",
                    Counts(t.reference), " | ", Counts(t.style), " |\n");
  }
  absl::StrAppend(&md, JudgeMarkdown(library.judge));
  absl::StrAppend(
      &md,
      "\nLeak: the result's content error (m) against its content clip and "
      "against the nearest library clip (the smallest mean over the "
      "library's clips); *nearer library* = pairs whose result is nearer a "
      "library clip than its own content.\n\n"
      "| Row | vs content | vs nearest library | nearer library |\n"
      "|---|---|---|---|\n");
  for (const eval::RowTable& t : library.rows) {
    absl::StrAppend(&md, "| ", eval::RowName(t.row), " | ",
                    Figure(t.content.mean), " | ", Figure(t.nearest_library),
                    " | ", t.nearer_library, "/", t.leak_pairs, " |\n");
  }
  absl::StrAppend(&md, QualityHeader("Row"),
                  QualityRow(absl::StrCat("real performance (",
                                          library.real.clips, " clip-pairs)"),
                             library.real.quality));
  for (const eval::RowTable& t : library.rows) {
    absl::StrAppend(&md, QualityRow(eval::RowName(t.row), t.quality));
  }
  absl::StrAppend(
      &md, CopyingMarkdown(library.copying, "leave-one-content-out library"));
  if (strengths.size() > 1) {
    absl::StrAppend(&md,
                    "\nStrength sweep: mean reference error / mean style "
                    "error vs real / pairs nearer the library, per method "
                    "and strength.\n\n| Method |");
    for (float s : strengths)
      absl::StrAppend(&md, absl::StrFormat(" s=%g |", s));
    absl::StrAppend(&md, "\n|---|");
    for (size_t k = 0; k < strengths.size(); ++k) absl::StrAppend(&md, "---|");
    absl::StrAppend(&md, "\n");
    for (stylize::Method m : methods) {
      absl::StrAppend(&md, "| ", MethodLabel(m), " |");
      for (float s : strengths) {
        for (const eval::RowTable& t : library.rows) {
          if (!(t.row == eval::RowId{eval::RowKind::kMethod, m, s})) continue;
          absl::StrAppend(&md, " ", Figure(t.reference.mean), " / ",
                          Figure(t.style.mean), " / ", t.nearer_library, "/",
                          t.leak_pairs, " |");
        }
      }
      absl::StrAppend(&md, "\n");
    }
  }
  return md;
}

}  // namespace

std::string ReportMarkdown(const eval::EvalReport& report, const Source& source,
                           const std::vector<stylize::Method>& methods) {
  std::string md;
  absl::StrAppend(
      &md, "Definition `", Str(eval::DefinitionName(report.definition)),
      "`, trim ", report.trim, " frames at ", eval::kMetricFps,
      " fps, FastDTW radius ", report.dtw_radius, ", style windows of ",
      eval::kStyleWindow, " frames (hop ", eval::kStyleHop, "); model `",
      source.model, "` (id ", report.model_id.substr(0, 16), "); ",
      report.clips, " clips",
      report.join ? ", joined per content and style" : "", "; contents ",
      absl::StrJoin(report.contents, ", "),
      absl::StrFormat("; lookahead %d", report.lookahead_tokens),
      report.foot_lock ? "" : "; no foot lock",
      report.library
          ? ""
          : absl::StrFormat("; strength %g", report.strengths.front()),
      ".\n\nCounts: *pairs* = pairs evaluated; *n* = pairs that "
      "define mean and worst / pairs that define w25 (four or "
      "more errors); *windows* = result windows scored.\n");
  for (const eval::ProtocolReport& p : report.protocols) {
    const std::string name = Str(eval::ProtocolName(p.protocol));
    absl::StrAppend(&md, "\n## ", name, "-scenario transfer (", p.pairs.size(),
                    " pairs)\n\n");
    absl::StrAppend(&md, MethodRows(p.methods));
    absl::StrAppend(
        &md, "\nTable 1 (", name, "; ", p.table1.pairs,
        " pairs with a reference): the real clip of the content in "
        "the target style scored as a result against the content "
        "clip and against the style clip.\n\n"
        "| Samples | E_content mean | worst | w25% | E_style mean | "
        "worst | w25% | n content | n style |\n"
        "|---|---|---|---|---|---|---|---|---|\n");
    absl::StrAppend(
        &md, "| Content | ",
        SixFigures(p.table1.content.content, p.table1.content.style), " | ",
        Counts(p.table1.content.content), " | ", Counts(p.table1.content.style),
        " |\n", "| Style | ",
        SixFigures(p.table1.style.content, p.table1.style.style), " | ",
        Counts(p.table1.style.content), " | ", Counts(p.table1.style.style),
        " |\n");
    absl::StrAppend(&md, "\nReference errors (", name,
                    "): hand trajectories of each result against the real "
                    "clip of the content in the target style, DTW-aligned.\n\n"
                    "| Method | mean | worst | w25% | n | aligned pairs |\n"
                    "|---|---|---|---|---|---|\n");
    for (const eval::MethodTable& t : p.methods) {
      absl::StrAppend(
          &md, "| ", MethodLabel(t.method), " | ", Figure(t.reference.mean),
          " | ", Figure(t.reference.worst), " | ", Figure(t.reference.w25),
          " | ", Counts(t.reference), " | ", t.reference.errors, " |\n");
    }
    absl::StrAppend(&md, QualityHeader("Method"));
    for (const eval::MethodTable& t : p.methods) {
      absl::StrAppend(&md, QualityRow(MethodLabel(t.method), t.quality));
    }
    absl::StrAppend(&md, CopyingMarkdown(p.copying, name));
    const std::vector<std::string> styles = TargetStyles(p);
    if (!styles.empty()) {
      absl::StrAppend(&md, "\nMean style error per target style (", name,
                      "; pairs defining it in brackets).\n\n| Style |");
      for (stylize::Method m : methods) {
        absl::StrAppend(&md, " ", Str(MethodName(m)), " |");
      }
      absl::StrAppend(&md, "\n|---|");
      for (size_t k = 0; k < methods.size(); ++k) absl::StrAppend(&md, "---|");
      absl::StrAppend(&md, "\n");
      for (const std::string& style : styles) {
        absl::StrAppend(&md, "| ", style, " |");
        for (const eval::MethodTable& t :
             eval::AggregateMethods(PairsOfStyle(p, style), methods)) {
          absl::StrAppend(&md, " ", Figure(t.style.mean), " (", t.style.pairs,
                          ") |");
        }
        absl::StrAppend(&md, "\n");
      }
    }
  }
  if (report.library) {
    absl::StrAppend(
        &md, LibraryMarkdown(*report.library, methods, report.strengths));
  }
  if (report.protocols.size() > 1) {
    const std::vector<eval::PairReport> all = AllPairs(report);
    absl::StrAppend(&md, "\n## All protocols pooled (", all.size(),
                    " pairs; the shape of Table 4)\n\n",
                    MethodRows(eval::AggregateMethods(all, methods)));
  }
  return md;
}

}  // namespace gestyle::cli
