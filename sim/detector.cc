#include "sim/detector.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

namespace voxcap {

DetectorFaults DetectorFaults::None() {
  DetectorFaults f;
  f.noise_px = f.hidden_noise_px = 0;
  f.miss = f.hidden_miss = 0;
  f.swap = f.pair_swap = 0;
  f.false_people = 0;
  f.merge = 0;
  return f;
}

std::array<Eigen::Vector3d, kCocoKeypoints> CocoKeypoints(const BodyPoints& p) {
  std::array<Eigen::Vector3d, kCocoKeypoints> k;
  const Eigen::Vector3d head = p[kHead];
  Eigen::Vector3d up = p[kHeadTop] - head;
  up = up.norm() > 1e-6 ? up.normalized() : Eigen::Vector3d::UnitZ();
  Eigen::Vector3d fwd = FacingDirection(p);
  fwd -= fwd.dot(up) * up;
  if (fwd.norm() < 1e-6) fwd = up.unitOrthogonal();
  fwd.normalize();
  const Eigen::Vector3d left = up.cross(fwd);
  k[0] = head + 0.01 * up + 0.105 * fwd;                   // nose
  k[1] = head + 0.035 * up + 0.085 * fwd + 0.032 * left;   // left eye
  k[2] = head + 0.035 * up + 0.085 * fwd - 0.032 * left;   // right eye
  k[3] = head + 0.075 * left;                              // left ear
  k[4] = head - 0.075 * left;                              // right ear
  const int body[12] = {kLShoulder, kRShoulder, kLElbow, kRElbow, kLWrist, kRWrist,
                        kLHip,      kRHip,      kLKnee,  kRKnee,  kLAnkle, kRAnkle};
  for (int i = 0; i < 12; ++i) k[5 + i] = p[body[i]];
  return k;
}

namespace {

struct Box {
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  bool Empty() const { return x1 < x0; }
  void Add(const Eigen::Vector2d& p) {
    x0 = std::min(x0, p.x()), y0 = std::min(y0, p.y()), x1 = std::max(x1, p.x()), y1 = std::max(y1, p.y());
  }
  double Area() const { return Empty() ? 0 : (x1 - x0) * (y1 - y0); }
};

double IoU(const Box& a, const Box& b) {
  if (a.Empty() || b.Empty()) return 0;
  const double w = std::min(a.x1, b.x1) - std::max(a.x0, b.x0), h = std::min(a.y1, b.y1) - std::max(a.y0, b.y0);
  if (w <= 0 || h <= 0) return 0;
  const double i = w * h;
  return i / (a.Area() + b.Area() - i);
}

void SwapPair(Detection2D* d, int k) { std::swap((*d)[k], (*d)[k + 1]); }

}  // namespace

KeypointFrame SyntheticDetector::Detect(const FrameTruth& truth) const {
  const DetectorFaults& f = faults_;
  KeypointFrame out;
  const size_t nv = rig_.cameras.size();
  out.views.resize(nv);
  out.owner.resize(nv);
  const size_t np = truth.people.size();
  std::vector<std::array<Eigen::Vector3d, kCocoKeypoints>> kp(np);
  for (size_t h = 0; h < np; ++h) kp[h] = CocoKeypoints(truth.people[h].points);
  for (size_t v = 0; v < nv; ++v) {
    const Camera& cam = rig_.cameras[v];
    // One stream per (seed, frame, view): a frame's faults do not depend on
    // which other frames were detected.
    std::seed_seq seq{static_cast<uint32_t>(f.seed), static_cast<uint32_t>(f.seed >> 32),
                      static_cast<uint32_t>(truth.frame), static_cast<uint32_t>(v)};
    std::mt19937_64 rng(seq);
    std::uniform_real_distribution<double> u(0, 1);
    std::normal_distribution<double> n01(0, 1);
    const Eigen::Vector3f centre = cam.CenterWorld().cast<float>();
    std::vector<Detection2D> dets(np);
    std::vector<Detection2D> clean(np);  // exact projections, for false people
    std::vector<Box> boxes(np);
    std::vector<double> depth(np, 0);
    std::vector<uint8_t> seen(np, 0);
    for (size_t h = 0; h < np; ++h) {
      depth[h] = (cam.cam_from_world * truth.people[h].points[kPelvis]).z();
      for (int k = 0; k < kCocoKeypoints; ++k) {
        Eigen::Vector2d px;
        if (!cam.Project(kp[h][k], &px) || !cam.InImage(px)) continue;
        clean[h][k] = {px.x(), px.y(), 1.0f};
        boxes[h].Add(px);
        ++out.keypoints;
        // Hidden: the line of sight passes through a capsule before the keypoint.
        const Eigen::Vector3f x = kp[h][k].cast<float>();
        const Eigen::Vector3f ray = x - centre;
        const float len = ray.norm();
        const Eigen::Vector3f dir = ray / len;
        bool hidden = false;
        for (size_t o = 0; o < np && !hidden; ++o)
          for (const Capsule& c : truth.people[o].body) {
            if (o == h && CapsuleDepth(c, x) > -0.03f) continue;  // the keypoint's own limb
            const float t = IntersectCapsule(c, centre, dir);
            if (t > 0 && t < len - 0.02f) {
              hidden = true;
              break;
            }
          }
        out.hidden += hidden;
        if (u(rng) < (hidden ? f.hidden_miss : f.miss)) continue;
        const double sigma = hidden ? f.hidden_noise_px : f.noise_px;
        const float conf = f.noise_px == 0 && f.miss == 0 ? 1.0f
                           : hidden ? static_cast<float>(0.3 + 0.35 * u(rng))
                                    : static_cast<float>(0.6 + 0.4 * u(rng));
        dets[h][k] = {px.x() + sigma * n01(rng), px.y() + sigma * n01(rng), conf};
        seen[h] = 1;
      }
      if (!seen[h]) continue;
      if (u(rng) < f.swap) {
        for (int k = kCocoLEye; k < kCocoKeypoints; k += 2) SwapPair(&dets[h], k);
        ++out.swapped;
      } else {
        bool any = false;
        for (int k = kCocoLEye; k < kCocoKeypoints; k += 2)
          if (u(rng) < f.pair_swap) SwapPair(&dets[h], k), any = true;
        out.swapped += any;
      }
    }
    // Merged people: the nearer one's detection with a limb of the other's.
    std::vector<uint8_t> gone(np, 0), merged(np, 0);
    for (size_t a = 0; a < np; ++a)
      for (size_t b = a + 1; b < np; ++b) {
        if (!seen[a] || !seen[b] || gone[a] || gone[b] || merged[a] || merged[b]) continue;
        if (IoU(boxes[a], boxes[b]) < 0.3 || !(u(rng) < f.merge)) continue;
        const size_t front = depth[a] <= depth[b] ? a : b, back = front == a ? b : a;
        static constexpr int kLimbs[4][3] = {{kCocoLShoulder, kCocoLElbow, kCocoLWrist},
                                             {kCocoRShoulder, kCocoRElbow, kCocoRWrist},
                                             {kCocoLHip, kCocoLKnee, kCocoLAnkle},
                                             {kCocoRHip, kCocoRKnee, kCocoRAnkle}};
        const int limb = std::min(3, static_cast<int>(4 * u(rng)));
        for (int k : kLimbs[limb])
          if (dets[back][k].confidence > 0) dets[front][k] = dets[back][k];
        gone[back] = 1;
        merged[front] = 1;
        ++out.merged;
      }
    std::vector<Detection2D> list;
    std::vector<int> owner;
    for (size_t h = 0; h < np; ++h)
      if (seen[h] && !gone[h]) list.push_back(dets[h]), owner.push_back(truth.people[h].id);
    // False people: someone's skeleton moved elsewhere and rescaled.
    std::poisson_distribution<int> count(f.false_people);
    const int fakes = f.false_people > 0 ? count(rng) : 0;
    for (int i = 0; i < fakes && np > 0; ++i) {
      const size_t h = std::min(np - 1, static_cast<size_t>(np * u(rng)));
      if (boxes[h].Empty()) continue;
      const double cx = 0.5 * (boxes[h].x0 + boxes[h].x1), cy = 0.5 * (boxes[h].y0 + boxes[h].y1);
      const double scale = 0.6 + 0.6 * u(rng);
      const double dx = (u(rng) < 0.5 ? -1 : 1) * (200 + 300 * u(rng)), dy = (u(rng) - 0.5) * 200;
      Detection2D d;
      for (int k = 0; k < kCocoKeypoints; ++k) {
        if (clean[h][k].confidence <= 0) continue;
        const Eigen::Vector2d px(cx + dx + scale * (clean[h][k].x - cx), cy + dy + scale * (clean[h][k].y - cy));
        if (!cam.InImage(px)) continue;
        d[k] = {px.x(), px.y(), static_cast<float>(0.3 + 0.4 * u(rng))};
      }
      list.push_back(d);
      owner.push_back(0);
      ++out.false_people;
    }
    std::vector<size_t> order(list.size());
    std::iota(order.begin(), order.end(), 0);
    std::shuffle(order.begin(), order.end(), rng);
    for (size_t i : order) out.views[v].push_back(list[i]), out.owner[v].push_back(owner[i]);
  }
  return out;
}

}  // namespace voxcap
