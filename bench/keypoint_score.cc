#include "bench/keypoint_score.h"

#include <map>
#include <set>

#include "sim/scene.h"
#include "sim/studio.h"

namespace voxcap {

nlohmann::json KeypointRun::ToJson() const {
  nlohmann::json j;
  j["views"] = views;
  j["people"] = people;
  j["frames"] = frames;
  j["skeletons"] = score.ToJson();
  j["unplaced_joint_share"] = Figure(unplaced_joint_share);
  auto share = [](int64_t a, int64_t b) { return b > 0 ? Figure(static_cast<double>(a) / static_cast<double>(b)) : Figure(NAN); };
  j["assembly"] = {{"frames", assembly_frames},
                   {"assembled_right", share(assembled_frames, assembly_frames)},
                   {"contact_frames", contact_frames},
                   {"contact_assembled_right", share(contact_assembled, contact_frames)}};
  j["identity"] = {{"switches", id_switches}, {"tracks", tracks}, {"phantom_tracks", phantom_tracks}};
  j["detector_faults"] = {{"keypoints", keypoints}, {"hidden", hidden}, {"merged", merged},
                          {"swapped", swapped}, {"false_people", false_people}};
  ms.WriteMs(j, "keypoints_frame");
  return j;
}

StatusOr<KeypointRun> RunKeypointScene(const std::string& scene_path, const KeypointRunOptions& o) {
  VOXCAP_ASSIGN_OR_RETURN(SceneSpec scene, LoadScene(scene_path));
  if (o.cameras > 0) VOXCAP_RETURN_IF_ERROR(UseRingOf(o.cameras, &scene));
  VOXCAP_ASSIGN_OR_RETURN(std::unique_ptr<Studio> studio, Studio::Create(scene));
  VOXCAP_ASSIGN_OR_RETURN(std::unique_ptr<CapturePipeline> pipe,
                          CapturePipeline::Create(studio->rig(), o.pipeline, nullptr));
  const SyntheticDetector detector(studio->rig(), o.faults);
  KeypointRun run;
  run.views = studio->num_views();
  run.people = static_cast<int>(scene.people.size());
  PoseScorer scorer;
  scorer.set_trace(o.trace);
  const int frames = o.max_frames > 0 ? std::min(o.max_frames, studio->num_frames()) : studio->num_frames();
  std::map<int, int> last_id;                  // true person -> track id last seen with
  std::map<int, std::map<int, int>> followed;  // track id -> true person -> frames
  int64_t joints = 0, unplaced = 0;
  for (int f = 0; f < frames; ++f) {
    const FrameTruth truth = studio->Truth(f);
    const KeypointFrame det = detector.Detect(truth);
    run.merged += det.merged;
    run.swapped += det.swapped;
    run.false_people += det.false_people;
    run.hidden += det.hidden;
    run.keypoints += det.keypoints;
    FrameOutput out;
    VOXCAP_RETURN_IF_ERROR(pipe->ProcessKeypoints(det.views, f, truth.timestamp_us, &out));
    run.ms.Add(out.timings.keypoints_ms);
    scorer.AddFrame(truth, out.poses);
    for (const PersonPose& p : out.poses)
      for (float c : p.confidence) joints += 1, unplaced += c <= 0;

    // Who each found person is: the owner of all its detections, or -1.
    // True people inside the capture volume's floor (the path tracks no one
    // outside it, as the voxel path cannot).
    std::set<int> inside;
    const Eigen::Vector3d lo = studio->volume().min_corner, hi = studio->volume().MaxCorner();
    for (const PersonTruth& t : truth.people) {
      const Eigen::Vector3d& at = t.points[kPelvis];
      if (at.x() >= lo.x() && at.y() >= lo.y() && at.x() <= hi.x() && at.y() <= hi.y()) inside.insert(t.id);
    }
    std::map<int, int> views_of;  // true id -> views with a detection of theirs
    for (const auto& owners : det.owner) {
      std::set<int> in_view(owners.begin(), owners.end());
      for (int id : in_view)
        if (id > 0 && inside.count(id)) ++views_of[id];
    }
    std::map<int, int> found;  // true id -> found people that are theirs alone
    bool extra = false;
    for (size_t i = 0; i < out.keypoint_people.size(); ++i) {
      int who = -2;
      for (const JointSource& s : out.keypoint_people[i].detections) {
        const int id = det.owner[static_cast<size_t>(s.view)][static_cast<size_t>(s.detection)];
        who = (who == -2 || who == id) ? id : -1;
      }
      if (who <= 0 || !inside.count(who)) {
        extra = true;
        continue;
      }
      ++found[who];
      const int track = out.keypoint_tracks[i];
      if (track == 0) continue;
      ++followed[track][who];
      auto [it, fresh] = last_id.emplace(who, track);
      if (!fresh && it->second != track) ++run.id_switches, it->second = track;
    }
    bool any = false, right = !extra;
    for (const auto& [id, n] : views_of) {
      if (n < 2) continue;
      any = true;
      right &= found.count(id) && found[id] == 1;
    }
    for (const auto& [id, n] : found) right &= views_of[id] >= 2 && n == 1;
    // Contact: two true people's limb capsules touch (the assembly's own measure, on the truth).
    bool contact = false;
    std::vector<KeypointPerson> truths(truth.people.size());
    for (size_t h = 0; h < truth.people.size(); ++h) {
      const auto k = CocoKeypoints(truth.people[h].points);
      for (int j = 0; j < kCocoKeypoints; ++j) truths[h].joints[j] = k[j], truths[h].confidence[j] = 1;
    }
    for (size_t a = 0; a < truths.size(); ++a)
      for (size_t b = a + 1; b < truths.size(); ++b)
        contact |= Interpenetration(truths[a], truths[b], o.pipeline.keypoints.assembly) > 0;
    if (any || extra) {
      ++run.assembly_frames;
      run.assembled_frames += right;
      if (contact) ++run.contact_frames, run.contact_assembled += right;
    }
  }
  run.frames = frames;
  run.score = scorer.Finish();
  run.unplaced_joint_share = joints > 0 ? static_cast<double>(unplaced) / static_cast<double>(joints) : NAN;
  run.tracks = pipe->keypoint_next_id() - 1;
  for (int id = 1; id <= run.tracks; ++id) run.phantom_tracks += followed.count(id) == 0;
  return run;
}

}  // namespace voxcap
