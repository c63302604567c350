// Temporal decoding of one person's pose (Shimosaka et al. eq. 2-3, Gammeter et al.):
// Viterbi over the top-K codebook candidates of each frame, with the
// codebook's sparse binary transitions (an entry may follow itself or any
// entry that followed it in a clip within a few frames) and a penalty for
// heading changes. Online with a fixed lag: after frame t the decision for
// frame t - lag is final.
//
// Log domain: a state's score = emission_scale * BC + max over previous states
// of (score + transition), transition = 0 when the codebook links the two
// entries, -jump_penalty otherwise, minus turn_penalty per angle bin turned
// beyond one. Besides the retrieved candidates, the successors of the best
// previous states are scored directly (at the previous heading and one bin
// either side), so a good path is not lost when retrieval misses it.
//
//   PoseDecoder dec(&codebook, {});
//   dec.Push(feature.values.data(), candidates);
//   PoseCandidate now = dec.Best(), final_state;
//   if (dec.Decided(&final_state)) ...  // frame t - lag
#pragma once

#include <deque>
#include <vector>

#include "pipeline/pose/codebook.h"
#include "core/bytes.h"

namespace voxcap {

struct DecodeOptions {
  int lag = 0;                  // frames until a decision is final
  float emission_scale = 100;   // log-likelihood per unit of Bhattacharyya coefficient
  float jump_penalty = 2.0f;    // transition the codebook has not seen
  float turn_penalty = 0.6f;    // per angle bin of heading change beyond one
  int successor_sources = 4;    // best previous states whose successors are proposed
  Status Check() const;
};

class PoseDecoder {
 public:
  PoseDecoder(const Codebook* codebook, const DecodeOptions& options);

  void Push(const float* sqrt_hist, const std::vector<PoseCandidate>& candidates);
  // The best state of the newest frame (lag 0).
  PoseCandidate Best() const;
  // The `n` best states of the frame Decided() answers for, best first
  // (their own scores, not the path's), for limb recombination.
  void RunnersUp(int n, std::vector<PoseCandidate>* out) const;
  // The final state of frame (newest - lag), once that many frames were pushed.
  bool Decided(PoseCandidate* out) const;
  void Reset() { layers_.clear(); }
  // The newest layer (where the next frame's transitions start), for a
  // checkpoint; RestoreNewest makes it the only layer, as if it were the
  // first frame. False (decoder unchanged) for bytes that are not one.
  void SaveNewest(ByteWriter* w) const;
  bool RestoreNewest(ByteReader* r);
  int frames() const { return frames_; }

 private:
  struct State {
    PoseCandidate c;
    float score = 0;
    int back = -1;  // index in the previous layer
  };
  float Transition(const State& from, const PoseCandidate& to) const;

  const Codebook* cb_;
  DecodeOptions o_;
  std::deque<std::vector<State>> layers_;  // newest at the back, at most lag + 1
  int frames_ = 0;
};

}  // namespace voxcap
