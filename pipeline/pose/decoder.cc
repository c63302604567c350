#include "pipeline/pose/decoder.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>

namespace voxcap {

Status DecodeOptions::Check() const {
  if (lag < 0 || lag > 120) return InvalidArgumentError("decode: lag must be 0..120 frames");
  if (!(emission_scale > 0) || jump_penalty < 0 || turn_penalty < 0 || successor_sources < 0)
    return InvalidArgumentError(
        "decode: emission_scale > 0 and non-negative penalties are required");
  return OkStatus();
}

PoseDecoder::PoseDecoder(const Codebook* codebook, const DecodeOptions& options)
    : cb_(codebook), o_(options) {}

float PoseDecoder::Transition(const State& from, const PoseCandidate& to) const {
  float t = cb_->HasTransition(from.c.entry, to.entry) ? 0.0f : -o_.jump_penalty;
  int turn = std::abs(to.shift - from.c.shift) % kAngleBins;
  turn = std::min(turn, kAngleBins - turn);
  if (turn > 1) t -= o_.turn_penalty * (turn - 1);
  return t;
}

void PoseDecoder::Push(const float* sqrt_hist, const std::vector<PoseCandidate>& candidates) {
  std::vector<PoseCandidate> props = candidates;
  if (!layers_.empty() && o_.successor_sources > 0) {
    const std::vector<State>& prev = layers_.back();
    std::vector<int> order(prev.size());
    for (size_t i = 0; i < prev.size(); ++i) order[i] = static_cast<int>(i);
    const int n = std::min<int>(o_.successor_sources, static_cast<int>(order.size()));
    std::partial_sort(order.begin(), order.begin() + n, order.end(),
                      [&](int a, int b) { return prev[a].score > prev[b].score; });
    for (int k = 0; k < n; ++k) {
      const State& s = prev[order[k]];
      for (int32_t e : cb_->Successors(s.c.entry))
        for (int d = -1; d <= 1; ++d) {
          PoseCandidate c;
          c.entry = e;
          c.shift = ((s.c.shift + d) % kAngleBins + kAngleBins) % kAngleBins;
          c.bc = ShiftedBc(sqrt_hist, cb_->Feature(e), c.shift);
          props.push_back(c);
        }
    }
    // One state per (entry, shift).
    std::sort(props.begin(), props.end(), [](const PoseCandidate& a, const PoseCandidate& b) {
      return a.entry != b.entry ? a.entry < b.entry : a.shift < b.shift;
    });
    props.erase(std::unique(props.begin(), props.end(),
                            [](const PoseCandidate& a, const PoseCandidate& b) {
                              return a.entry == b.entry && a.shift == b.shift;
                            }),
                props.end());
  }
  std::vector<State> layer(props.size());
  float best = -std::numeric_limits<float>::infinity();
  for (size_t j = 0; j < props.size(); ++j) {
    State& s = layer[j];
    s.c = props[j];
    float from = 0;
    if (!layers_.empty()) {
      from = -std::numeric_limits<float>::infinity();
      const std::vector<State>& prev = layers_.back();
      for (size_t i = 0; i < prev.size(); ++i) {
        const float v = prev[i].score + Transition(prev[i], s.c);
        if (v > from) {
          from = v;
          s.back = static_cast<int>(i);
        }
      }
    }
    s.score = from + o_.emission_scale * s.c.bc;
    best = std::max(best, s.score);
  }
  for (State& s : layer) s.score -= best;  // keeps the scores bounded
  layers_.push_back(std::move(layer));
  while (static_cast<int>(layers_.size()) > o_.lag + 1) {
    layers_.pop_front();
    for (State& s : layers_.front()) s.back = -1;
  }
  ++frames_;
}

PoseCandidate PoseDecoder::Best() const {
  if (layers_.empty() || layers_.back().empty()) return {};
  const std::vector<State>& l = layers_.back();
  return std::max_element(l.begin(), l.end(),
                          [](const State& a, const State& b) { return a.score < b.score; })
      ->c;
}

void PoseDecoder::RunnersUp(int n, std::vector<PoseCandidate>* out) const {
  out->clear();
  if (layers_.empty()) return;
  std::vector<State> l = layers_.front();
  n = std::min<int>(n, static_cast<int>(l.size()));
  std::partial_sort(l.begin(), l.begin() + n, l.end(),
                    [](const State& a, const State& b) { return a.score > b.score; });
  for (int i = 0; i < n; ++i) out->push_back(l[i].c);
}

bool PoseDecoder::Decided(PoseCandidate* out) const {
  if (frames_ <= o_.lag || layers_.empty() || layers_.back().empty()) return false;
  const std::vector<State>& l = layers_.back();
  int idx = static_cast<int>(std::max_element(l.begin(), l.end(), [](const State& a,
                                                                     const State& b) {
                               return a.score < b.score;
                             }) - l.begin());
  for (int k = static_cast<int>(layers_.size()) - 1; k > 0 && idx >= 0; --k)
    idx = layers_[k][idx].back;
  if (idx < 0) return false;
  *out = layers_.front()[idx].c;
  return true;
}

void PoseDecoder::SaveNewest(ByteWriter* w) const {
  if (layers_.empty()) {
    w->Varint(0);
    return;
  }
  const std::vector<State>& l = layers_.back();
  w->Varint(l.size());
  for (const State& s : l) {
    w->Varint(static_cast<uint64_t>(s.c.entry));
    w->Varint(static_cast<uint64_t>(s.c.shift));
    w->F32(s.c.bc);
    w->F32(s.score);
  }
}

bool PoseDecoder::RestoreNewest(ByteReader* r) {
  uint64_t n;
  // Each state takes at least 10 bytes.
  if (!r->Varint(&n) || n > r->left() / 10) return false;
  std::vector<State> layer(n);
  for (State& s : layer) {
    uint64_t entry, shift;
    if (!r->Varint(&entry) || entry >= static_cast<uint64_t>(cb_->size())) return false;
    if (!r->Varint(&shift) || shift >= static_cast<uint64_t>(kAngleBins)) return false;
    if (!r->F32(&s.c.bc) || !std::isfinite(s.c.bc) || !r->F32(&s.score) || !std::isfinite(s.score)) return false;
    s.c.entry = static_cast<int>(entry);
    s.c.shift = static_cast<int>(shift);
  }
  layers_.clear();
  frames_ = 0;
  if (!layer.empty()) {
    layers_.push_back(std::move(layer));
    frames_ = 1;
  }
  return true;
}

}  // namespace voxcap
