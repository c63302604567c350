#include "pipeline/keypoints/assemble.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>

#include "pipeline/geometry/triangulate.h"

namespace voxcap {

Status AssemblyOptions::Check() const {
  if (!(min_link > 0) || !(min_symmetry_ratio >= 0 && min_symmetry_ratio <= 1) || !(min_limb_m >= 0) ||
      !(max_limb_m > min_limb_m) || min_body_joints < 1 || min_body_joints > 12 || min_views < 2 ||
      !(contact_m >= 0) || !(limb_radius_m >= 0) || !(trunk_radius_m >= 0))
    return InvalidArgumentError(
        "keypoints: assembly needs min_link > 0, min_symmetry_ratio in [0, 1], 0 <= min_limb_m < "
        "max_limb_m, min_body_joints in 1..12, min_views >= 2, contact_m and radii >= 0");
  return OkStatus();
}

int KeypointPerson::body_joints() const {
  int n = 0;
  for (int k = kCocoLShoulder; k < kCocoKeypoints; ++k) n += confidence[k] > 0;
  return n;
}

namespace {

// Limbs between adjacent keypoints, proximal first.
constexpr int kLimbs[][2] = {
    {kCocoLShoulder, kCocoLElbow}, {kCocoLElbow, kCocoLWrist}, {kCocoRShoulder, kCocoRElbow},
    {kCocoRElbow, kCocoRWrist},    {kCocoLHip, kCocoLKnee},    {kCocoLKnee, kCocoLAnkle},
    {kCocoRHip, kCocoRKnee},       {kCocoRKnee, kCocoRAnkle},  {kCocoLShoulder, kCocoLHip},
    {kCocoRShoulder, kCocoRHip},   {kCocoLShoulder, kCocoRShoulder}, {kCocoLHip, kCocoRHip}};
// Mirrored limbs (indices into kLimbs) for the symmetry term: upper arms,
// forearms, thighs, shins, shoulder-to-hip sides.
constexpr int kMirrored[][2] = {{0, 2}, {1, 3}, {4, 6}, {5, 7}, {8, 9}};
constexpr int kNumLimbCapsules = 8;  // kLimbs[0..7]: arms and legs

// The closest distance between segments p0-p1 and q0-q1 (Ericson, Real-Time
// Collision Detection §5.1.9, clamped parameters).
double SegmentDistance(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& q0,
                       const Eigen::Vector3d& q1) {
  const Eigen::Vector3d d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  double s = 0, t = 0;
  constexpr double kEps = 1e-12;
  if (a <= kEps && e <= kEps) return r.norm();
  if (a <= kEps) {
    t = std::clamp(f / e, 0.0, 1.0);
  } else {
    const double c = d1.dot(r);
    if (e <= kEps) {
      s = std::clamp(-c / a, 0.0, 1.0);
    } else {
      const double b = d1.dot(d2), denom = a * e - b * b;
      s = denom > kEps ? std::clamp((b * f - c * e) / denom, 0.0, 1.0) : 0.0;
      t = (b * s + f) / e;
      if (t < 0) {
        t = 0;
        s = std::clamp(-c / a, 0.0, 1.0);
      } else if (t > 1) {
        t = 1;
        s = std::clamp((b - c) / a, 0.0, 1.0);
      }
    }
  }
  return ((p0 + s * d1) - (q0 + t * d2)).norm();
}

struct Capsule3 {
  Eigen::Vector3d a, b;
  double r;
};

std::vector<Capsule3> Capsules(const KeypointPerson& p, const AssemblyOptions& o) {
  std::vector<Capsule3> c;
  for (int i = 0; i < kNumLimbCapsules; ++i)
    if (p.confidence[kLimbs[i][0]] > 0 && p.confidence[kLimbs[i][1]] > 0)
      c.push_back({p.joints[kLimbs[i][0]], p.joints[kLimbs[i][1]], o.limb_radius_m});
  if (p.confidence[kCocoLHip] > 0 && p.confidence[kCocoRHip] > 0 && p.confidence[kCocoLShoulder] > 0 &&
      p.confidence[kCocoRShoulder] > 0)
    c.push_back({0.5 * (p.joints[kCocoLHip] + p.joints[kCocoRHip]),
                 0.5 * (p.joints[kCocoLShoulder] + p.joints[kCocoRShoulder]), o.trunk_radius_m});
  return c;
}

// A point standing for where the person is (hips, else shoulders, else any
// joint), for the contact test; false when the person has no joint.
bool Anchor(const KeypointPerson& p, Eigen::Vector3d* at) {
  for (const auto& [l, r] : {std::pair{kCocoLHip, kCocoRHip}, std::pair{kCocoLShoulder, kCocoRShoulder}})
    if (p.confidence[l] > 0 && p.confidence[r] > 0) {
      *at = 0.5 * (p.joints[l] + p.joints[r]);
      return true;
    }
  for (int k = 0; k < kCocoKeypoints; ++k)
    if (p.confidence[k] > 0) {
      *at = p.joints[k];
      return true;
    }
  return false;
}

// How far a person falls short of the symmetry term: the summed shortfall
// of each mirrored pair's ratio below the threshold.
double SymmetryDeficit(const KeypointPerson& p, const AssemblyOptions& o) {
  double deficit = 0;
  for (const auto& m : kMirrored) {
    const int* a = kLimbs[m[0]];
    const int* b = kLimbs[m[1]];
    if (p.confidence[a[0]] <= 0 || p.confidence[a[1]] <= 0 || p.confidence[b[0]] <= 0 ||
        p.confidence[b[1]] <= 0)
      continue;
    const double la = (p.joints[a[0]] - p.joints[a[1]]).norm(), lb = (p.joints[b[0]] - p.joints[b[1]]).norm();
    const double ratio = std::min(la, lb) / std::max(1e-9, std::max(la, lb));
    deficit += std::max(0.0, o.min_symmetry_ratio - ratio);
  }
  return deficit;
}

class Assembler {
 public:
  Assembler(const std::vector<Camera>& cameras, const std::vector<std::vector<Detection2D>>& views,
            const AssociationOptions& a, const AssemblyOptions& o)
      : cameras_(cameras), views_(views), a_(a), o_(o) {
    offset_.resize(views.size() + 1, 0);
    for (size_t v = 0; v < views.size(); ++v) offset_[v + 1] = offset_[v] + static_cast<int>(views[v].size());
    n_ = offset_.back();
    for (size_t v = 0; v < views.size(); ++v)
      for (size_t d = 0; d < views[v].size(); ++d) view_of_.push_back(static_cast<int>(v));
    link_.assign(static_cast<size_t>(n_) * static_cast<size_t>(n_), 0.0);
  }

  Status Link(const std::vector<JointCandidate>& candidates) {
    for (const JointCandidate& c : candidates) {
      for (const JointSource& s : c.sources)
        if (s.view < 0 || s.view >= static_cast<int>(views_.size()) || s.detection < 0 ||
            s.detection >= static_cast<int>(views_[static_cast<size_t>(s.view)].size()))
          return InvalidArgumentError("keypoints: a joint candidate names view " + std::to_string(s.view) +
                                      " detection " + std::to_string(s.detection) + ", which is not there");
      for (size_t i = 0; i < c.sources.size(); ++i)
        for (size_t j = i + 1; j < c.sources.size(); ++j) {
          const int x = Id(c.sources[i]), y = Id(c.sources[j]);
          At(x, y) += c.confidence;
          At(y, x) += c.confidence;
        }
    }
    return OkStatus();
  }

  // Agglomerative clustering of the detections, strongest link first, never
  // two detections of one view together. Returns clusters of detection ids.
  std::vector<std::vector<int>> Cluster() const {
    std::vector<double> cl = link_;  // cluster-to-cluster link, rows of the surviving clusters
    std::vector<std::vector<int>> members(static_cast<size_t>(n_));
    std::vector<uint32_t> mask(static_cast<size_t>(n_));
    for (int i = 0; i < n_; ++i) {
      members[static_cast<size_t>(i)] = {i};
      mask[static_cast<size_t>(i)] = 1u << view_of_[static_cast<size_t>(i)];
    }
    const auto N = static_cast<size_t>(n_);
    for (;;) {
      double best = o_.min_link;
      int ba = -1, bb = -1;
      for (size_t i = 0; i < N; ++i) {
        if (members[i].empty()) continue;
        for (size_t j = i + 1; j < N; ++j) {
          if (members[j].empty() || (mask[i] & mask[j]) != 0) continue;
          const double mean = cl[i * N + j] / static_cast<double>(members[i].size() * members[j].size());
          if (mean >= best) best = mean, ba = static_cast<int>(i), bb = static_cast<int>(j);
        }
      }
      if (ba < 0) break;
      const auto a = static_cast<size_t>(ba), b = static_cast<size_t>(bb);
      members[a].insert(members[a].end(), members[b].begin(), members[b].end());
      members[b].clear();
      mask[a] |= mask[b];
      for (size_t k = 0; k < N; ++k) {
        cl[a * N + k] += cl[b * N + k];
        cl[k * N + a] = cl[a * N + k];
      }
    }
    std::vector<std::vector<int>> out;
    for (std::vector<int>& m : members)
      if (!m.empty()) {
        std::sort(m.begin(), m.end());
        out.push_back(std::move(m));
      }
    return out;
  }

  // The link of detection `id` to the detections of a cluster (itself left out).
  double LinkTo(int id, const std::vector<int>& c) const {
    double s = 0;
    for (int m : c)
      if (m != id) s += link_[static_cast<size_t>(id) * static_cast<size_t>(n_) + static_cast<size_t>(m)];
    return s;
  }

  // The person of a cluster: each keypoint triangulated from the cluster's
  // detections alone; a view whose left and right disagree, swapped, agree
  // is swapped back; then the limb checks.
  KeypointPerson Triangulated(const std::vector<int>& cluster) const {
    KeypointPerson p;
    for (int id : cluster) p.detections.push_back({view_of_[static_cast<size_t>(id)], id - offset_[static_cast<size_t>(view_of_[static_cast<size_t>(id)])]});
    std::vector<std::vector<uint8_t>> swap(cluster.size(), std::vector<uint8_t>(kCocoKeypoints, 0));
    std::array<std::vector<uint8_t>, kCocoKeypoints> inlier;
    TriangulateAll(p, swap, &inlier);
    // Swaps: both keypoints of a mirrored pair found, the view agreeing with
    // neither, and each within reach of the other's projection.
    bool any = false;
    for (size_t i = 0; i < cluster.size(); ++i) {
      const JointSource& src = p.detections[i];
      const Camera& cam = cameras_[static_cast<size_t>(src.view)];
      const Detection2D& det = views_[static_cast<size_t>(src.view)][static_cast<size_t>(src.detection)];
      bool swapped = false;
      for (int k = kCocoLEye; k < kCocoKeypoints; k += 2) {
        const int m = k + 1;
        if (p.confidence[k] <= 0 || p.confidence[m] <= 0 || !Usable(src.view, det[k]) || !Usable(src.view, det[m]))
          continue;
        if (inlier[k][i] || inlier[m][i]) continue;
        Eigen::Vector2d pk, pm;
        if (!cam.Project(p.joints[k], &pk) || !cam.Project(p.joints[m], &pm)) continue;
        const Eigen::Vector2d xk(det[k].x, det[k].y), xm(det[m].x, det[m].y);
        if ((pk - xm).norm() <= a_.max_reprojection_px && (pm - xk).norm() <= a_.max_reprojection_px) {
          swap[i][k] = swap[i][m] = 1;
          swapped = true;
        }
      }
      p.swapped_views += swapped;
      any |= swapped;
    }
    if (any) TriangulateAll(p, swap, &inlier);
    Check(&p);
    return p;
  }

  // Whether a person is close enough to another for the contact check.
  bool Close(const KeypointPerson& a, const KeypointPerson& b) const {
    Eigen::Vector3d x, y;
    return Anchor(a, &x) && Anchor(b, &y) && (x - y).head<2>().norm() <= o_.contact_m;
  }

  bool Keep(const KeypointPerson& p) const {
    return static_cast<int>(p.detections.size()) >= o_.min_views && p.body_joints() >= o_.min_body_joints;
  }

  // How many of a detection's usable keypoints lie within reach of a
  // person's projected joints, and how many it has that the person has too.
  std::pair<int, int> Agreement(const KeypointPerson& p, int id) const {
    const int v = view_of_[static_cast<size_t>(id)];
    const Detection2D& det = views_[static_cast<size_t>(v)][static_cast<size_t>(id - offset_[static_cast<size_t>(v)])];
    int agree = 0, both = 0;
    for (int k = 0; k < kCocoKeypoints; ++k) {
      if (p.confidence[k] <= 0 || !Usable(v, det[k])) continue;
      ++both;
      Eigen::Vector2d px;
      if (cameras_[static_cast<size_t>(v)].Project(p.joints[k], &px) &&
          (px - Eigen::Vector2d(det[k].x, det[k].y)).norm() <= a_.max_reprojection_px)
        ++agree;
    }
    return {agree, both};
  }

  int view_of(int id) const { return view_of_[static_cast<size_t>(id)]; }
  int n() const { return n_; }

 private:
  int Id(const JointSource& s) const { return offset_[static_cast<size_t>(s.view)] + s.detection; }
  double& At(int x, int y) { return link_[static_cast<size_t>(x) * static_cast<size_t>(n_) + static_cast<size_t>(y)]; }
  bool Usable(int view, const Keypoint2D& k) const {
    return k.confidence >= a_.min_confidence && k.confidence > 0 &&
           cameras_[static_cast<size_t>(view)].InImage(Eigen::Vector2d(k.x, k.y));
  }

  void TriangulateAll(KeypointPerson& p, const std::vector<std::vector<uint8_t>>& swap,
                      std::array<std::vector<uint8_t>, kCocoKeypoints>* inlier) const {
    TriangulationOptions t;
    t.max_reprojection_px = a_.max_reprojection_px;
    t.min_views = 2;
    double sq = 0;
    int count = 0;
    std::vector<ViewPixel> seen;
    std::vector<int> which;
    for (int k = 0; k < kCocoKeypoints; ++k) {
      (*inlier)[k].assign(p.detections.size(), 0);
      seen.clear();
      which.clear();
      for (size_t i = 0; i < p.detections.size(); ++i) {
        const JointSource& s = p.detections[i];
        const Keypoint2D& kp = views_[static_cast<size_t>(s.view)][static_cast<size_t>(s.detection)][swap[i][k] ? CocoMirror(k) : k];
        if (!Usable(s.view, kp)) continue;
        seen.push_back({s.view, Eigen::Vector2d(kp.x, kp.y), kp.confidence});
        which.push_back(static_cast<int>(i));
      }
      p.confidence[k] = 0;
      p.views[k] = 0;
      if (seen.size() < 2) continue;
      const std::optional<TriangulatedPoint> r = Triangulate(cameras_, seen, t);
      if (!r) continue;
      p.joints[k] = r->point;
      p.views[k] = static_cast<int>(r->inliers.size());
      double c = 0;
      for (int i : r->inliers) {
        (*inlier)[k][static_cast<size_t>(which[static_cast<size_t>(i)])] = 1;
        c += seen[static_cast<size_t>(i)].weight;
      }
      p.confidence[k] = static_cast<float>(c / static_cast<double>(r->inliers.size()));
      sq += r->rms_px * r->rms_px * static_cast<double>(r->inliers.size());
      count += static_cast<int>(r->inliers.size());
    }
    p.rms_px = count > 0 ? std::sqrt(sq / count) : 0;
  }

  // Drops a joint (the one of `a`, `b` the fewer views saw; on a tie the
  // less confident, then `b`).
  static void DropWeaker(KeypointPerson* p, int a, int b) {
    const bool drop_a = p->views[a] < p->views[b] || (p->views[a] == p->views[b] && p->confidence[a] < p->confidence[b]);
    const int k = drop_a ? a : b;
    p->confidence[k] = 0;
    p->views[k] = 0;
  }

  // Limbs a body cannot have, then the symmetry term, until nothing changes.
  void Check(KeypointPerson* p) const {
    for (bool changed = true; changed;) {
      changed = false;
      for (const auto& l : kLimbs) {
        if (p->confidence[l[0]] <= 0 || p->confidence[l[1]] <= 0) continue;
        const double len = (p->joints[l[0]] - p->joints[l[1]]).norm();
        if (len >= o_.min_limb_m && len <= o_.max_limb_m) continue;
        DropWeaker(p, l[0], l[1]);
        changed = true;
      }
      // The face: within a head's reach of the shoulders, where they are.
      if (p->confidence[kCocoLShoulder] > 0 && p->confidence[kCocoRShoulder] > 0) {
        const Eigen::Vector3d mid = 0.5 * (p->joints[kCocoLShoulder] + p->joints[kCocoRShoulder]);
        for (int k = kCocoNose; k <= kCocoREar; ++k)
          if (p->confidence[k] > 0 && (p->joints[k] - mid).norm() > o_.max_limb_m) {
            p->confidence[k] = 0;
            p->views[k] = 0;
            changed = true;
          }
      }
      for (const auto& m : kMirrored) {
        const int* a = kLimbs[m[0]];
        const int* b = kLimbs[m[1]];
        if (p->confidence[a[0]] <= 0 || p->confidence[a[1]] <= 0 || p->confidence[b[0]] <= 0 ||
            p->confidence[b[1]] <= 0)
          continue;
        const double la = (p->joints[a[0]] - p->joints[a[1]]).norm(), lb = (p->joints[b[0]] - p->joints[b[1]]).norm();
        if (std::min(la, lb) >= o_.min_symmetry_ratio * std::max(la, lb)) continue;
        DropWeaker(p, a[1], b[1]);  // the distal joints: the proximal ones hold other limbs too
        changed = true;
      }
    }
  }

  const std::vector<Camera>& cameras_;
  const std::vector<std::vector<Detection2D>>& views_;
  const AssociationOptions& a_;
  const AssemblyOptions& o_;
  std::vector<int> offset_, view_of_;
  int n_ = 0;
  std::vector<double> link_;
};

}  // namespace

bool FloorPosition(const KeypointPerson& person, Eigen::Vector2d* floor) {
  Eigen::Vector3d at;
  if (!Anchor(person, &at)) return false;
  *floor = at.head<2>();
  return true;
}

double Interpenetration(const KeypointPerson& a, const KeypointPerson& b, const AssemblyOptions& o) {
  double deepest = 0;
  const std::vector<Capsule3> ca = Capsules(a, o), cb = Capsules(b, o);
  for (const Capsule3& x : ca)
    for (const Capsule3& y : cb) deepest = std::max(deepest, x.r + y.r - SegmentDistance(x.a, x.b, y.a, y.b));
  return deepest;
}

Status AssemblePeople(const std::vector<Camera>& cameras, const std::vector<std::vector<Detection2D>>& views,
                      const std::vector<JointCandidate>& candidates, const AssociationOptions& association,
                      const AssemblyOptions& options, std::vector<KeypointPerson>* out) {
  out->clear();
  VOXCAP_RETURN_IF_ERROR(association.Check());
  VOXCAP_RETURN_IF_ERROR(options.Check());
  if (views.size() != cameras.size() || views.size() > static_cast<size_t>(kMaxKeypointViews))
    return InvalidArgumentError("keypoints: " + std::to_string(views.size()) + " views of detections for " +
                                std::to_string(cameras.size()) + " cameras (at most " +
                                std::to_string(kMaxKeypointViews) + ")");
  size_t total = 0;
  for (size_t v = 0; v < views.size(); ++v) {
    total += views[v].size();
    if (views[v].size() > static_cast<size_t>(kMaxDetectionsPerView))
      return InvalidArgumentError("keypoints: view " + std::to_string(v) + " holds too many detections");
  }
  if (total > static_cast<size_t>(kMaxDetectionsPerFrame))
    return InvalidArgumentError("keypoints: " + std::to_string(total) + " detections in the frame set (at most " +
                                std::to_string(kMaxDetectionsPerFrame) + ")");
  Assembler as(cameras, views, association, options);
  VOXCAP_RETURN_IF_ERROR(as.Link(candidates));
  std::vector<std::vector<int>> clusters = as.Cluster();
  std::vector<KeypointPerson> people(clusters.size());
  for (size_t c = 0; c < clusters.size(); ++c) people[c] = as.Triangulated(clusters[c]);

  // The contact check (papers/003's post-assembly, with the terms a sparse
  // rig needs): two close people whose detections in one view could be
  // either's (the swapped assignment keeps most of the link) take the
  // assignment with the smaller interpenetration plus symmetry shortfall.
  for (size_t x = 0; x < clusters.size(); ++x)
    for (size_t y = x + 1; y < clusters.size(); ++y) {
      if (!as.Keep(people[x]) || !as.Keep(people[y]) || !as.Close(people[x], people[y])) continue;
      auto cost = [&](const KeypointPerson& a, const KeypointPerson& b) {
        return Interpenetration(a, b, options) + SymmetryDeficit(a, options) + SymmetryDeficit(b, options);
      };
      for (int v = 0; v < static_cast<int>(views.size()); ++v) {
        auto in_view = [&](const std::vector<int>& c) {
          for (size_t i = 0; i < c.size(); ++i)
            if (as.view_of(c[i]) == v) return static_cast<int>(i);
          return -1;
        };
        const int ix = in_view(clusters[x]), iy = in_view(clusters[y]);
        if (ix < 0 || iy < 0) continue;
        // The two detections' links to the rest of their own person and to
        // the rest of the other: with the swap keeping less than 0.7 of
        // them, the evidence is clear.
        const int dx = clusters[x][static_cast<size_t>(ix)], dy = clusters[y][static_cast<size_t>(iy)];
        const double own = as.LinkTo(dx, clusters[x]) + as.LinkTo(dy, clusters[y]);
        const double swapped = as.LinkTo(dx, clusters[y]) + as.LinkTo(dy, clusters[x]);
        if (swapped < 0.7 * own) continue;
        std::vector<int> sx = clusters[x], sy = clusters[y];
        std::swap(sx[static_cast<size_t>(ix)], sy[static_cast<size_t>(iy)]);
        std::sort(sx.begin(), sx.end());
        std::sort(sy.begin(), sy.end());
        KeypointPerson px = as.Triangulated(sx), py = as.Triangulated(sy);
        if (!as.Keep(px) || !as.Keep(py)) continue;
        if (cost(px, py) + 0.02 < cost(people[x], people[y])) {
          clusters[x] = std::move(sx);
          clusters[y] = std::move(sy);
          people[x] = std::move(px);
          people[y] = std::move(py);
        }
      }
    }

  // Detections left out (too weak a link: few keypoints passed the
  // confidence, or a view the candidates missed) join the person whose
  // projected joints most of their keypoints agree with, if that person has
  // no detection in their view yet.
  std::vector<uint8_t> taken(static_cast<size_t>(as.n()), 0);
  for (size_t c = 0; c < clusters.size(); ++c)
    if (as.Keep(people[c]))
      for (int id : clusters[c]) taken[static_cast<size_t>(id)] = 1;
  for (int id = 0; id < as.n(); ++id) {
    if (taken[static_cast<size_t>(id)]) continue;
    int best = -1, best_agree = 0;
    for (size_t c = 0; c < clusters.size(); ++c) {
      if (!as.Keep(people[c])) continue;
      bool has_view = false;
      for (int m : clusters[c]) has_view |= as.view_of(m) == as.view_of(id);
      if (has_view) continue;
      const auto [agree, both] = as.Agreement(people[c], id);
      if (agree >= 3 && 2 * agree >= both && agree > best_agree) best = static_cast<int>(c), best_agree = agree;
    }
    if (best < 0) continue;
    std::vector<int>& c = clusters[static_cast<size_t>(best)];
    c.push_back(id);
    std::sort(c.begin(), c.end());
    people[static_cast<size_t>(best)] = as.Triangulated(c);
    taken[static_cast<size_t>(id)] = 1;
  }

  for (KeypointPerson& p : people)
    if (as.Keep(p)) out->push_back(std::move(p));
  for (size_t i = 0; i < out->size(); ++i)
    for (size_t j = i + 1; j < out->size(); ++j) {
      const double d = Interpenetration((*out)[i], (*out)[j], options);
      (*out)[i].interpenetration_m = std::max((*out)[i].interpenetration_m, d);
      (*out)[j].interpenetration_m = std::max((*out)[j].interpenetration_m, d);
    }
  return OkStatus();
}

}  // namespace voxcap
