// `gestyle eval --json`: every figure of the report, the per-pair scores
// behind the tables, and the settings and inputs that produced them.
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

json AggregateJson(const eval::Aggregate& a) {
  return {{"mean", Optional(a.mean)}, {"worst", Optional(a.worst)},
          {"w25", Optional(a.w25)},   {"pairs", a.pairs},
          {"pairs_w25", a.pairs_w25}, {"errors", a.errors}};
}

json ScoresJson(const eval::Scores& s) {
  json j;
  j["content"] = SummaryJson(s.content);
  j["style"] = SummaryJson(s.style);
  j["style"]["result_windows"] = s.result_windows;
  j["style"]["style_windows"] = s.style_windows;
  return j;
}

// The copying figures a pair's diagnostics and a method's table share
// (eval::SwapDiagnostics, eval::CopyingTable).
template <typename Copying>
json BankUseJson(const Copying& c) {
  return {{"bank_tokens", c.bank_tokens},
          {"same_position_mass", c.same_position_mass},
          {"same_position_chance", c.same_position_chance},
          {"effective_bank_size", c.effective_bank_size},
          {"top_clip_share", c.top_clip_share},
          {"top_clip_chance", c.top_clip_chance}};
}

json DiagnosticsJson(const eval::SwapDiagnostics& d) {
  json j = BankUseJson(d);
  j["content_tokens"] = d.content_tokens;
  j["top_clip"] = d.top_clip;
  return j;
}

json CopyingJson(const std::vector<eval::CopyingTable>& tables) {
  json j = json::object();
  for (const eval::CopyingTable& t : tables) {
    json& method = j[Str(MethodName(t.method))];
    method = BankUseJson(t);
    method["pairs"] = t.pairs;
  }
  return j;
}

json QualityTotalsJson(const eval::QualityTotals& q) {
  return {{"rotation_step_p99_deg", Optional(q.rotation_step_p99_deg)},
          {"rotation_step_ratio", Optional(q.rotation_step_ratio)},
          {"foot_skate_cm_per_s", Optional(q.foot_skate_cm_per_s)},
          {"contact_share_left", Optional(q.contact_share_left)},
          {"contact_share_right", Optional(q.contact_share_right)},
          {"penetration_cm", Optional(q.penetration_cm)},
          {"penetration_max_cm", Optional(q.penetration_max_cm)}};
}

json MethodsJson(const std::vector<eval::MethodTable>& tables) {
  json mj = json::object();
  for (const eval::MethodTable& t : tables) {
    json tj;
    tj["pairs"] = t.pairs;
    tj["content"] = AggregateJson(t.content);
    tj["style"] = AggregateJson(t.style);
    tj["style"]["result_windows"] = t.result_windows;
    tj["style"]["style_windows"] = t.style_windows;
    tj["reference"] = AggregateJson(t.reference);
    tj["quality"] = QualityTotalsJson(t.quality);
    mj[Str(MethodName(t.method))] = tj;
  }
  return mj;
}

// ------------------------------------------- leave-one-content-out output

json RowIdJson(const eval::RowId& row) {
  json j;
  j["name"] = eval::RowName(row);
  switch (row.kind) {
    case eval::RowKind::kContent:
      j["kind"] = "content";
      break;
    case eval::RowKind::kReconstruction:
      j["kind"] = "reconstruction";
      j["strength"] = 0.0;
      break;
    case eval::RowKind::kMethod:
      j["kind"] = "method";
      j["method"] = Str(MethodName(row.method));
      j["strength"] = row.strength;
      break;
  }
  return j;
}

json RowTableJson(const eval::RowTable& t) {
  json j = RowIdJson(t.row);
  j["pairs"] = t.pairs;
  j["reference"] = AggregateJson(t.reference);
  j["style_vs_real"] = AggregateJson(t.style);
  j["leak"] = {{"content_error", AggregateJson(t.content)},
               {"nearest_library_error", Optional(t.nearest_library)},
               {"pairs", t.leak_pairs},
               {"nearer_library", t.nearer_library}};
  j["quality"] = QualityTotalsJson(t.quality);
  return j;
}

json RecognitionJson(const eval::Recognition& r) {
  return {{"recognised", r.recognised},
          {"judged", r.judged},
          {"fraction", Optional(r.Fraction())}};
}

json RecognitionTableJson(const eval::RecognitionTable& t) {
  json by_style = json::object();
  for (const auto& [style, r] : t.by_style)
    by_style[style] = RecognitionJson(r);
  json confusion = json::object();
  for (const auto& [target, row] : t.confusion) {
    json predicted = json::object();
    for (const auto& [style, n] : row) predicted[style] = n;
    confusion[target] = predicted;
  }
  return {{"overall", RecognitionJson(t.overall)},
          {"seen", RecognitionJson(t.seen)},
          {"held_out", RecognitionJson(t.held_out)},
          {"by_style", by_style},
          {"confusion", confusion},
          {"top_prediction",
           {{"style",
             t.top_prediction.empty() ? json(nullptr) : json(t.top_prediction)},
            {"count", t.top_prediction_count}}}};
}

json VerdictJson(const eval::JudgeVerdict& v, const std::string& target) {
  return {{"predicted", v.predicted_style()},
          {"predicted_score", v.scores[v.predicted]},
          {"target_score", Optional(v.ScoreOf(target))},
          {"recognised", v.Recognises(target)}};
}

json JudgementJson(const std::optional<eval::StyleJudgement>& j,
                   const std::string& target) {
  if (!j) return nullptr;
  return {{"full", VerdictJson(j->full, target)},
          {"dynamics", VerdictJson(j->dynamics, target)}};
}

json JudgeReportJson(const eval::JudgeReport& judge) {
  json j;
  j["definition"] =
      "leave-one-content-out shrinkage LDA on upper-body joint rotations in "
      "the body frame (eval/include/gestyle/eval/style_judge.h)";
  json joints = json::array();
  for (std::string_view name : eval::JudgeJointNames()) {
    joints.push_back(Str(name));
  }
  j["features"] = {{"joints", joints},
                   {"posture", eval::kPostureFeatures},
                   {"dynamics", eval::kDynamicsFeatures},
                   {"fps", eval::kJudgeFps},
                   {"step_frames", eval::kDynamicsStepFrames}};
  j["classes"] = judge.styles;
  j["chance"] = judge.styles.empty()
                    ? json(nullptr)
                    : json(1.0 / static_cast<double>(judge.styles.size()));
  j["takes"] = judge.takes;
  j["held_out_styles"] = judge.held_out_styles;
  json contents = json::array();
  for (const eval::JudgedContent& c : judge.contents) {
    contents.push_back(
        {{"content", c.content},
         {"training_takes", c.training_takes},
         {"classes", c.classes},
         {"shrinkage",
          {{"full", c.shrinkage_full}, {"dynamics", c.shrinkage_dynamics}}},
         {"error", c.error.empty() ? json(nullptr) : json(c.error)}});
  }
  j["contents"] = contents;
  json rows = json::array();
  for (const eval::JudgeRowTable& t : judge.rows) {
    json r =
        t.row ? RowIdJson(*t.row) : json{{"name", t.name}, {"kind", "real"}};
    r["motions"] = t.motions;
    r["judged"] = t.judged;
    r["full"] = RecognitionTableJson(t.full);
    r["dynamics"] = RecognitionTableJson(t.dynamics);
    rows.push_back(r);
  }
  j["rows"] = rows;
  return j;
}

json LibraryJson(const eval::LibraryReport& library) {
  json j;
  j["pairs"] = library.pairs.size();
  json rows = json::array();
  for (const eval::RowTable& t : library.rows) rows.push_back(RowTableJson(t));
  j["rows"] = rows;
  j["copying"] = CopyingJson(library.copying);
  j["style_judge"] = JudgeReportJson(library.judge);
  const eval::QualityTotals& real = library.real.quality;
  j["real"] = {{"clips", library.real.clips},
               {"rotation_step_p99_deg", Optional(real.rotation_step_p99_deg)},
               {"foot_skate_cm_per_s", Optional(real.foot_skate_cm_per_s)},
               {"contact_share_left", Optional(real.contact_share_left)},
               {"contact_share_right", Optional(real.contact_share_right)}};
  json pairs = json::array();
  for (const eval::LibraryPairReport& p : library.pairs) {
    json pj;
    pj["content"] = p.content;
    pj["target_style"] = p.target_style;
    pj["library"] = p.library;
    pj["library_tokens"] = p.library_tokens;
    json copying = json::object();
    for (const eval::MethodCopying& c : p.copying) {
      copying[Str(MethodName(c.method))] = DiagnosticsJson(c.diagnostics);
    }
    pj["copying"] = copying;
    pj["references"] = p.references;
    json rq = json::array();
    for (const eval::MotionQuality& q : p.reference_quality) {
      rq.push_back(QualityJson(q));
    }
    pj["reference_quality"] = rq;
    json rj = json::array();
    for (const std::optional<eval::StyleJudgement>& r :
         p.reference_judgements) {
      rj.push_back(JudgementJson(r, p.target_style));
    }
    pj["reference_judgements"] = rj;
    json scores = json::array();
    for (const eval::GroundTruthScore& s : p.rows) {
      json sj = RowIdJson(s.row);
      json reference = json::array(), style = json::array();
      for (const eval::Summary& r : s.reference) {
        reference.push_back(SummaryJson(r));
      }
      for (const eval::Summary& r : s.style) style.push_back(SummaryJson(r));
      sj["reference"] = reference;
      sj["style_vs_real"] = style;
      sj["content_error"] = SummaryJson(s.content);
      sj["nearest_library_error"] = Optional(s.nearest_library);
      sj["nearest_library_clip"] = s.nearest_library_clip.empty()
                                       ? json(nullptr)
                                       : json(s.nearest_library_clip);
      const std::optional<bool> nearer = eval::NearerLibrary(s);
      sj["nearer_library"] = nearer ? json(*nearer) : json(nullptr);
      sj["quality"] = QualityJson(s.quality, s.against_content);
      sj["judge"] = JudgementJson(s.judgement, p.target_style);
      scores.push_back(sj);
    }
    pj["rows"] = scores;
    pairs.push_back(pj);
  }
  j["pair_results"] = pairs;
  return j;
}

// One pair of a protocol: its inputs, each method's scores and Table 1's.
json PairJson(const eval::PairReport& pair) {
  json one;
  one["content"] = pair.content;
  one["style"] = pair.style;
  one["target_style"] = pair.target_style;
  one["style_tokens"] = pair.style_tokens;
  one["reference"] =
      pair.reference.empty() ? json(nullptr) : json(pair.reference);
  json per_method = json::object();
  for (const eval::MethodPairScore& m : pair.methods) {
    json s = ScoresJson(m.scores);
    s["reference"] = m.reference ? SummaryJson(*m.reference) : json(nullptr);
    if (m.copying) s["copying"] = DiagnosticsJson(*m.copying);
    s["quality"] = QualityJson(m.quality, m.against_content);
    per_method[Str(MethodName(m.method))] = s;
  }
  one["methods"] = per_method;
  if (pair.table1_content && pair.table1_style) {
    one["table1"] = {{"content", ScoresJson(*pair.table1_content)},
                     {"style", ScoresJson(*pair.table1_style)}};
  } else {
    one["table1"] = nullptr;
  }
  return one;
}

// One protocol's tables (by method, by target style, Table 1) and pairs.
json ProtocolJson(const eval::ProtocolReport& p,
                  const std::vector<stylize::Method>& methods) {
  json pj;
  pj["pairs"] = p.pairs.size();
  pj["methods"] = MethodsJson(p.methods);
  pj["copying"] = CopyingJson(p.copying);
  pj["table1"] = {
      {"pairs", p.table1.pairs},
      {"content",
       {{"content", AggregateJson(p.table1.content.content)},
        {"style", AggregateJson(p.table1.content.style)}}},
      {"style",
       {{"content", AggregateJson(p.table1.style.content)},
        {"style", AggregateJson(p.table1.style.style)}}},
  };
  json by_style = json::object();
  for (const std::string& style : TargetStyles(p)) {
    const std::vector<eval::PairReport> pairs = PairsOfStyle(p, style);
    json sj = json::object();
    for (const eval::MethodTable& t : eval::AggregateMethods(pairs, methods)) {
      sj[Str(MethodName(t.method))] = {{"pairs", t.pairs},
                                       {"content", AggregateJson(t.content)},
                                       {"style", AggregateJson(t.style)}};
    }
    by_style[style] = sj;
  }
  pj["by_style"] = by_style;
  json pairs = json::array();
  for (const eval::PairReport& pair : p.pairs) pairs.push_back(PairJson(pair));
  pj["pair_results"] = pairs;
  return pj;
}

}  // namespace

json ReportJson(const eval::EvalReport& report, const model::Model& model,
                const Source& source,
                const std::vector<stylize::Method>& methods,
                const std::vector<std::string>& styles) {
  json j;
  j["definition"] = Str(eval::DefinitionName(report.definition));
  j["trim"] = report.trim;
  j["fps"] = eval::kMetricFps;
  j["dtw_radius"] = report.dtw_radius;
  j["style_window"] = eval::kStyleWindow;
  j["style_hop"] = eval::kStyleHop;
  j["join"] = report.join;
  j["style_library"] = Str(eval::StyleLibraryName(report.style_library));
  j["contents"] = report.contents;
  j["strengths"] = report.strengths;
  j["lookahead"] = report.lookahead_tokens;
  j["foot_lock"] = report.foot_lock;
  j["model"] = {{"source", source.model},
                {"id", report.model_id},
                {"provenance", model.metadata().provenance},
                {"holdout_styles", model.metadata().holdout_styles}};
  j["data"] = {{"dir", source.data},
               {"manifest", source.manifest},
               {"clips", report.clips},
               {"groups", report.groups},
               {"unrecognised", source.unrecognised}};
  json method_names = json::array();
  for (stylize::Method m : methods) method_names.push_back(Str(MethodName(m)));
  j["methods"] = method_names;
  j["styles"] = styles;
  json protocols = json::object();
  for (const eval::ProtocolReport& p : report.protocols) {
    protocols[Str(eval::ProtocolName(p.protocol))] = ProtocolJson(p, methods);
  }
  j["protocols"] = protocols;
  if (report.library) j["leave_one_content_out"] = LibraryJson(*report.library);
  if (report.protocols.size() > 1) {
    const std::vector<eval::PairReport> all = AllPairs(report);
    json names = json::array();
    for (const eval::ProtocolReport& p : report.protocols) {
      names.push_back(Str(eval::ProtocolName(p.protocol)));
    }
    j["combined"] = {
        {"protocols", names},
        {"pairs", all.size()},
        {"methods", MethodsJson(eval::AggregateMethods(all, methods))}};
  }
  return j;
}

}  // namespace gestyle::cli
