// The report's tables: pair reports aggregated per method, per row and per
// judge verdict (protocol.h).
#include <algorithm>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "gestyle/eval/protocol.h"

namespace gestyle::eval {

std::string RowName(const RowId& row) {
  switch (row.kind) {
    case RowKind::kContent:
      return "content (unchanged)";
    case RowKind::kReconstruction:
      return "auto-encoder reconstruction";
    case RowKind::kMethod:
      break;
  }
  return absl::StrFormat(
      "%s s=%g", std::string(stylize::MethodName(row.method)), row.strength);
}

std::optional<bool> NearerLibrary(const GroundTruthScore& score) {
  if (!score.content.mean || !score.nearest_library) return std::nullopt;
  return *score.nearest_library < *score.content.mean;
}

namespace {

// Mean of the defined values, absent when none is.
class OptionalMean {
 public:
  void Add(const std::optional<double>& v) {
    if (!v) return;
    sum_ += *v;
    ++n_;
  }
  std::optional<double> Get() const {
    return n_ > 0 ? std::optional<double>(sum_ / n_) : std::nullopt;
  }

 private:
  double sum_ = 0;
  int n_ = 0;
};

// QualityTotals of results added one by one.
class QualityMeans {
 public:
  // `against` absent for a result without a content (a real take).
  void Add(const MotionQuality& q,
           const std::optional<QualityAgainstContent>& against) {
    rotation_.Add(q.rotation_step_p99_deg);
    skate_.Add(q.foot_skate_cm_per_s);
    left_.Add(q.contact_share_left);
    right_.Add(q.contact_share_right);
    if (!against) return;
    ratio_.Add(against->rotation_step_ratio);
    penetration_.Add(against->penetration_cm);
    penetration_max_ =
        std::max(penetration_max_.value_or(0.0), against->penetration_cm);
  }
  QualityTotals Get() const {
    return QualityTotals{.rotation_step_p99_deg = rotation_.Get(),
                         .rotation_step_ratio = ratio_.Get(),
                         .foot_skate_cm_per_s = skate_.Get(),
                         .contact_share_left = left_.Get(),
                         .contact_share_right = right_.Get(),
                         .penetration_cm = penetration_.Get(),
                         .penetration_max_cm = penetration_max_};
  }

 private:
  OptionalMean rotation_, ratio_, skate_, left_, right_, penetration_;
  std::optional<double> penetration_max_;
};

}  // namespace

std::vector<RowTable> AggregateRows(absl::Span<const LibraryPairReport> pairs) {
  std::vector<RowId> ids;
  for (const LibraryPairReport& p : pairs) {
    for (const GroundTruthScore& r : p.rows) {
      if (std::find(ids.begin(), ids.end(), r.row) == ids.end()) {
        ids.push_back(r.row);
      }
    }
  }
  std::vector<RowTable> tables;
  for (const RowId& id : ids) {
    RowTable t;
    t.row = id;
    std::vector<Summary> reference, style, content;
    OptionalMean nearest;
    QualityMeans quality;
    for (const LibraryPairReport& p : pairs) {
      for (const GroundTruthScore& r : p.rows) {
        if (!(r.row == id)) continue;
        ++t.pairs;
        reference.insert(reference.end(), r.reference.begin(),
                         r.reference.end());
        style.insert(style.end(), r.style.begin(), r.style.end());
        content.push_back(r.content);
        nearest.Add(r.nearest_library);
        if (std::optional<bool> nearer = NearerLibrary(r)) {
          ++t.leak_pairs;
          if (*nearer) ++t.nearer_library;
        }
        quality.Add(r.quality, r.against_content);
      }
    }
    t.reference = AggregateSummaries(reference);
    t.style = AggregateSummaries(style);
    t.content = AggregateSummaries(content);
    t.nearest_library = nearest.Get();
    t.quality = quality.Get();
    tables.push_back(std::move(t));
  }
  return tables;
}

QualityTable AggregateReferenceQuality(
    absl::Span<const LibraryPairReport> pairs) {
  QualityTable t;
  QualityMeans quality;
  for (const LibraryPairReport& p : pairs) {
    for (const MotionQuality& q : p.reference_quality) {
      ++t.clips;
      quality.Add(q, std::nullopt);
    }
  }
  t.quality = quality.Get();
  return t;
}

namespace {

void CountVerdict(const JudgeVerdict& verdict, const std::string& target,
                  bool held_out, RecognitionTable& table) {
  const bool hit = verdict.Recognises(target);
  for (Recognition* r :
       {&table.overall, held_out ? &table.held_out : &table.seen,
        &table.by_style[target]}) {
    ++r->judged;
    if (hit) ++r->recognised;
  }
  ++table.confusion[target][verdict.predicted_style()];
}

void FindTopPrediction(RecognitionTable& table) {
  std::map<std::string, int> predicted;
  for (const auto& [target, row] : table.confusion) {
    for (const auto& [style, n] : row) predicted[style] += n;
  }
  for (const auto& [style, n] : predicted) {
    if (n > table.top_prediction_count) {
      table.top_prediction = style;
      table.top_prediction_count = n;
    }
  }
}

}  // namespace

std::vector<JudgeRowTable> AggregateJudgements(
    absl::Span<const LibraryPairReport> pairs,
    absl::Span<const std::string> held_out_styles) {
  auto add = [&](JudgeRowTable& t, const std::optional<StyleJudgement>& j,
                 const std::string& target) {
    ++t.motions;
    if (!j || !j->full.ScoreOf(target) || !j->dynamics.ScoreOf(target)) {
      return;
    }
    ++t.judged;
    const bool held_out =
        std::find(held_out_styles.begin(), held_out_styles.end(), target) !=
        held_out_styles.end();
    CountVerdict(j->full, target, held_out, t.full);
    CountVerdict(j->dynamics, target, held_out, t.dynamics);
  };
  std::vector<JudgeRowTable> tables;
  JudgeRowTable real;
  real.name = std::string(kRealTakesRow);
  std::set<int> seen_references;
  for (const LibraryPairReport& p : pairs) {
    for (size_t k = 0; k < p.pair.references.size(); ++k) {
      if (!seen_references.insert(p.pair.references[k]).second) continue;
      add(real,
          k < p.reference_judgements.size() ? p.reference_judgements[k]
                                            : std::nullopt,
          p.target_style);
    }
  }
  tables.push_back(std::move(real));
  for (const RowTable& row : AggregateRows(pairs)) {
    JudgeRowTable t;
    t.name = RowName(row.row);
    t.row = row.row;
    for (const LibraryPairReport& p : pairs) {
      for (const GroundTruthScore& r : p.rows) {
        if (r.row == row.row) add(t, r.judgement, p.target_style);
      }
    }
    tables.push_back(std::move(t));
  }
  for (JudgeRowTable& t : tables) {
    FindTopPrediction(t.full);
    FindTopPrediction(t.dynamics);
  }
  return tables;
}

Aggregate AggregateSummaries(absl::Span<const Summary> summaries) {
  Aggregate a;
  double mean = 0, worst = 0, w25 = 0;
  for (const Summary& s : summaries) {
    a.errors += s.count;
    if (s.mean && s.worst) {
      mean += *s.mean;
      worst += *s.worst;
      ++a.pairs;
    }
    if (s.w25) {
      w25 += *s.w25;
      ++a.pairs_w25;
    }
  }
  if (a.pairs > 0) {
    a.mean = mean / a.pairs;
    a.worst = worst / a.pairs;
  }
  if (a.pairs_w25 > 0) a.w25 = w25 / a.pairs_w25;
  return a;
}

Scores ToScores(const Metrics& metrics) {
  return Scores{metrics.content, metrics.style, metrics.result_windows,
                metrics.style_windows};
}

std::vector<MethodTable> AggregateMethods(
    absl::Span<const PairReport> pairs,
    absl::Span<const stylize::Method> methods) {
  std::vector<MethodTable> tables;
  for (stylize::Method method : methods) {
    MethodTable t;
    t.method = method;
    std::vector<Summary> content, style, reference;
    QualityMeans quality;
    for (const PairReport& p : pairs) {
      for (const MethodPairScore& m : p.methods) {
        if (m.method != method) continue;
        ++t.pairs;
        quality.Add(m.quality, m.against_content);
        content.push_back(m.scores.content);
        style.push_back(m.scores.style);
        t.result_windows += m.scores.result_windows;
        t.style_windows += m.scores.style_windows;
        if (m.reference) reference.push_back(*m.reference);
      }
    }
    t.content = AggregateSummaries(content);
    t.style = AggregateSummaries(style);
    t.reference = AggregateSummaries(reference);
    t.quality = quality.Get();
    tables.push_back(std::move(t));
  }
  return tables;
}

Table1 AggregateTable1(absl::Span<const PairReport> pairs) {
  Table1 t;
  std::vector<Summary> cc, cs, sc, ss;
  for (const PairReport& p : pairs) {
    if (!p.table1_content || !p.table1_style) continue;
    ++t.pairs;
    cc.push_back(p.table1_content->content);
    cs.push_back(p.table1_content->style);
    sc.push_back(p.table1_style->content);
    ss.push_back(p.table1_style->style);
  }
  t.content = Table1Row{AggregateSummaries(cc), AggregateSummaries(cs)};
  t.style = Table1Row{AggregateSummaries(sc), AggregateSummaries(ss)};
  return t;
}

std::vector<CopyingTable> AggregateCopying(
    absl::Span<const MethodCopying> rows,
    absl::Span<const stylize::Method> methods) {
  std::vector<CopyingTable> tables;
  for (stylize::Method method : methods) {
    CopyingTable t;
    t.method = method;
    for (const MethodCopying& r : rows) {
      if (r.method != method) continue;
      const SwapDiagnostics& d = r.diagnostics;
      ++t.pairs;
      t.bank_tokens += d.bank_tokens;
      t.same_position_mass += d.same_position_mass;
      t.same_position_chance += d.same_position_chance;
      t.effective_bank_size += d.effective_bank_size;
      t.top_clip_share += d.top_clip_share;
      t.top_clip_chance += d.top_clip_chance;
    }
    if (t.pairs == 0) continue;
    for (double* v :
         {&t.bank_tokens, &t.same_position_mass, &t.same_position_chance,
          &t.effective_bank_size, &t.top_clip_share, &t.top_clip_chance}) {
      *v /= t.pairs;
    }
    tables.push_back(t);
  }
  return tables;
}

}  // namespace gestyle::eval
