#include "bench/label_score.h"

#include <algorithm>
#include <set>

#include "pipeline/label/components.h"

namespace voxcap {

LabelScorer::LabelScorer(const Volume& volume, int num_people, int min_person_voxels,
                         int birth_frames)
    : volume_(volume), num_people_(num_people), min_voxels_(min_person_voxels),
      birth_frames_(birth_frames) {}

void LabelScorer::AddFrame(const Hull& hull, const VoxelTruth& truth,
                           const std::vector<int32_t>& labels) {
  const size_t np = static_cast<size_t>(num_people_);
  Frame fr;
  fr.counts.resize(np);
  fr.body.assign(np, 0);
  fr.cc_right.assign(np, 0);
  // Owner of each hull voxel (0 = none: phantom volume).
  std::vector<int> owner(hull.voxels.size(), 0);
  for (size_t i = 0; i < hull.voxels.size(); ++i) {
    owner[i] = truth.labels[hull.voxels[i]];  // the person's 1-based id in the scene
    if (owner[i] > num_people_) owner[i] = 0;
  }
  std::set<int> seen;
  for (size_t i = 0; i < hull.voxels.size(); ++i) {
    if (labels[i] != 0) seen.insert(labels[i]);
    const int p = owner[i];
    if (p == 0) continue;
    ++fr.body[p - 1];
    ++fr.counts[p - 1][labels[i]];
  }
  for (int id : seen) ++id_life_[id];
  Components cc;
  ConnectedComponents6(volume_, hull.voxels, nullptr, &cc);
  // Per component: body voxels per person; the majority person owns it.
  std::vector<std::map<int, int64_t>> per_comp(cc.count + 1);
  for (size_t i = 0; i < hull.voxels.size(); ++i) {
    if (owner[i]) ++per_comp[cc.label[i]][owner[i]];
  }
  for (int c = 1; c <= cc.count; ++c) {
    int best = 0;
    int64_t best_n = 0;
    int people_in = 0;
    for (const auto& [p, n] : per_comp[c]) {
      people_in += n >= 20;  // a few stray voxels of a neighbour do not make a merge
      if (n > best_n) best = p, best_n = n;
    }
    if (people_in >= 2) fr.contact = true;
    if (best) fr.cc_right[best - 1] += best_n;
  }
  frames_.push_back(std::move(fr));
}

LabelScore LabelScorer::Finish() const {
  LabelScore s;
  const size_t np = static_cast<size_t>(num_people_);
  s.people = static_cast<int>(np);
  s.frames = static_cast<int64_t>(frames_.size());
  // Which frames are scored for each person: from entering + birth latency on.
  std::vector<int64_t> enter(np, -1);
  for (size_t p = 0; p < np; ++p) {
    for (size_t f = 0; f < frames_.size(); ++f) {
      // The labeler's minimum is for hull voxels; a hull holds about twice
      // the true body's voxels (hull precision 0.5-0.65, docs/carving.md),
      // so a true body half that size is a person the labeler can find (a
      // slim 1.55 m dancer's body is ~0.04 m^3, under the hull minimum).
      if (2 * frames_[f].body[p] >= min_voxels_) {
        enter[p] = static_cast<int64_t>(f);
        break;
      }
    }
  }
  auto scored = [&](size_t p, size_t f) {
    return enter[p] >= 0 && static_cast<int64_t>(f) >= enter[p] + birth_frames_ - 1 &&
           frames_[f].body[p] > 0;
  };
  // Id -> person by majority over the sequence.
  std::map<int, std::vector<int64_t>> id_votes;
  for (const Frame& fr : frames_) {
    for (size_t p = 0; p < np; ++p) {
      for (const auto& [id, n] : fr.counts[p]) {
        if (id == 0) continue;
        auto& v = id_votes[id];
        v.resize(np, 0);
        v[p] += n;
      }
    }
  }
  std::map<int, int> id_person;  // id -> person index
  for (const auto& [id, v] : id_votes) {
    id_person[id] = static_cast<int>(std::max_element(v.begin(), v.end()) - v.begin());
  }
  int64_t right = 0, total = 0, c_right = 0, c_total = 0, cc_right = 0, cc_c_right = 0;
  std::vector<int> dominant_prev(np, 0);
  std::set<int> dominant_ever;
  s.birth_delay.assign(np, -1);
  for (size_t f = 0; f < frames_.size(); ++f) {
    const Frame& fr = frames_[f];
    for (size_t p = 0; p < np; ++p) {
      if (fr.body[p] == 0) continue;
      // The id holding most of this person's voxels, if it holds a majority.
      int dom = 0;
      for (const auto& [id, n] : fr.counts[p]) {
        if (id != 0 && 2 * n > fr.body[p]) dom = id;
      }
      if (dom) {
        dominant_ever.insert(dom);
        if (s.birth_delay[p] < 0 && enter[p] >= 0) {
          s.birth_delay[p] = static_cast<int>(static_cast<int64_t>(f) - enter[p]);
        }
        if (dominant_prev[p] && dominant_prev[p] != dom) ++s.id_switches;
        dominant_prev[p] = dom;
      }
      if (!scored(p, f)) continue;
      int64_t ok = 0;
      for (const auto& [id, n] : fr.counts[p]) {
        if (id != 0 && id_person.at(id) == static_cast<int>(p)) ok += n;
      }
      right += ok;
      total += fr.body[p];
      cc_right += fr.cc_right[p];
      if (fr.contact) {
        c_right += ok;
        c_total += fr.body[p];
        cc_c_right += fr.cc_right[p];
      }
    }
    s.contact_frames += fr.contact;
  }
  s.accuracy = total ? static_cast<double>(right) / total : 0;
  s.contact_accuracy = c_total ? static_cast<double>(c_right) / c_total : 0;
  s.cc_accuracy = total ? static_cast<double>(cc_right) / total : 0;
  s.cc_contact_accuracy = c_total ? static_cast<double>(cc_c_right) / c_total : 0;
  s.tracks = static_cast<int>(id_life_.size());
  for (const auto& [id, life] : id_life_) {
    if (dominant_ever.count(id)) continue;
    ++s.phantom_tracks;
    s.longest_phantom_frames = std::max(s.longest_phantom_frames, life);
  }
  return s;
}

nlohmann::json LabelScore::ToJson() const {
  nlohmann::json j;
  j["people"] = people;
  j["frames"] = frames;
  j["contact_frames"] = contact_frames;
  j["voxel_accuracy"] = accuracy;
  j["contact_voxel_accuracy"] = contact_frames ? nlohmann::json(contact_accuracy) : nlohmann::json();
  j["plain_components_voxel_accuracy"] = cc_accuracy;
  j["plain_components_contact_voxel_accuracy"] =
      contact_frames ? nlohmann::json(cc_contact_accuracy) : nlohmann::json();
  j["id_switches"] = id_switches;
  j["birth_delay_frames"] = birth_delay;
  j["tracks"] = tracks;
  j["phantom_tracks"] = phantom_tracks;
  j["longest_phantom_track_frames"] = longest_phantom_frames;
  return j;
}

}  // namespace voxcap
