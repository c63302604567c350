// Scores per-voxel person labels against the studio's ground truth (used by
// voxcap-eval and the labeling accuracy tests).
//
// Only hull voxels that are truly some person's body count (phantom voxels of
// the visual hull have no true owner). Track ids are mapped to people by
// majority over the whole sequence, so an identity switch costs accuracy.
// Plain 6-connected components are scored beside, with the most generous
// mapping (each frame's components to people by majority, an oracle identity).
//
//   LabelScorer scorer(volume, people, labeler.min_person_voxels(), birth_frames);
//   scorer.AddFrame(hull, studio.Voxels(truth), labeled.voxel_track);
//   LabelScore s = scorer.Finish();
#pragma once

#include <cstdint>
#include <map>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/carve/carver.h"
#include "pipeline/geometry/volume.h"
#include "sim/studio.h"

namespace voxcap {

struct LabelScore {
  int people = 0;
  int64_t frames = 0;
  int64_t contact_frames = 0;       // frames in which plain components merge two people
  double accuracy = 0;              // share of scored body voxels with their person's id
  double contact_accuracy = 0;      // the same over contact frames
  double cc_accuracy = 0;           // plain components, per-frame oracle mapping
  double cc_contact_accuracy = 0;
  int id_switches = 0;              // a person's dominant id changing between two ids
  std::vector<int> birth_delay;     // per person: frames from entering to having an id (-1 never)
  int tracks = 0;                   // ids ever given
  int phantom_tracks = 0;           // ids that were never some person's dominant id
  int longest_phantom_frames = 0;
  nlohmann::json ToJson() const;
};

class LabelScorer {
 public:
  // A person "is in" the volume from the first frame with at least
  // `min_person_voxels` of their body carved; the first `birth_frames - 1`
  // frames after that (the designed birth latency) are not scored.
  // `num_people`: the scene's people (truth ids 1..num_people).
  LabelScorer(const Volume& volume, int num_people, int min_person_voxels, int birth_frames);
  void AddFrame(const Hull& hull, const VoxelTruth& truth, const std::vector<int32_t>& labels);
  LabelScore Finish() const;

 private:
  struct Frame {
    std::vector<std::map<int, int64_t>> counts;  // per person: id -> body voxels with it
    std::vector<int64_t> body;                   // per person: carved body voxels
    std::vector<int64_t> cc_right;               // per person: right under plain components
    bool contact = false;
  };
  Volume volume_;
  int num_people_, min_voxels_, birth_frames_;
  std::vector<Frame> frames_;
  std::map<int, int> id_life_;  // id -> frames seen
};

}  // namespace voxcap
