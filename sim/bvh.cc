#include "sim/bvh.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>
#include <string_view>

#include <Eigen/Geometry>

namespace voxcap {
namespace {

struct Token {
  std::string_view text;
  int line = 0;
};

// Splits on whitespace, keeping line numbers. A BVH file is a token stream; the
// MOTION block alone can be millions of numbers, so this avoids copies.
class Tokenizer {
 public:
  explicit Tokenizer(std::string_view s) : s_(s) {}
  bool Next(Token* t) {
    while (pos_ < s_.size()) {
      const char c = s_[pos_];
      if (c == '\n') {
        ++line_;
      } else if (c != ' ' && c != '\t' && c != '\r' && c != '\f' && c != '\v') {
        break;
      }
      ++pos_;
    }
    if (pos_ >= s_.size()) {
      t->text = {};
      t->line = line_;
      return false;
    }
    const size_t start = pos_;
    while (pos_ < s_.size() && !std::isspace(static_cast<unsigned char>(s_[pos_]))) ++pos_;
    t->text = s_.substr(start, pos_ - start);
    t->line = line_;
    return true;
  }
  int line() const { return line_; }

 private:
  std::string_view s_;
  size_t pos_ = 0;
  int line_ = 1;
};

bool ParseDouble(std::string_view s, double* v) {
  const char* b = s.data();
  const char* e = s.data() + s.size();
  if (b != e && *b == '+') ++b;
  auto [p, ec] = std::from_chars(b, e, *v);
  return ec == std::errc() && p == e && std::isfinite(*v);
}

class Parser {
 public:
  Parser(std::string_view text, std::string name)
      : tok_(text), name_(std::move(name)), text_size_(text.size()) {}

  StatusOr<BvhMotion> Parse() {
    Token t;
    if (!tok_.Next(&t) || t.text != "HIERARCHY") return Error(t, "expected 'HIERARCHY'");
    if (!tok_.Next(&t) || t.text != "ROOT") return Error(t, "expected 'ROOT'");
    VOXCAP_RETURN_IF_ERROR(ParseJoint(-1, false));
    if (!tok_.Next(&t)) return Error(t, "expected 'MOTION', file ends");
    if (t.text == "ROOT") return Error(t, "more than one ROOT is not supported");
    if (t.text != "MOTION") return Error(t, "expected 'MOTION' or end of hierarchy, got '" +
                                                std::string(t.text) + "'");
    if (!tok_.Next(&t) || t.text != "Frames:") return Error(t, "expected 'Frames:'");
    double frames = 0;
    if (!tok_.Next(&t) || !ParseDouble(t.text, &frames) || frames < 0 ||
        frames != std::floor(frames)) {
      return Error(t, "expected a frame count after 'Frames:'");
    }
    Token t2;
    if (!tok_.Next(&t) || t.text != "Frame" || !tok_.Next(&t2) || t2.text != "Time:") {
      return Error(t, "expected 'Frame Time:'");
    }
    if (!tok_.Next(&t) || !ParseDouble(t.text, &m_.frame_time) || !(m_.frame_time > 0)) {
      return Error(t, "expected a positive frame time");
    }
    m_.num_frames = static_cast<int>(frames);
    if (m_.num_channels == 0) return Error(t, "the hierarchy has no channels");
    const size_t n = static_cast<size_t>(m_.num_frames) * m_.num_channels;
    // Every value takes at least two characters ("0 "): a frame count the text
    // cannot hold is an error, not a giant allocation.
    if (n > text_size_ / 2 + 1) {
      return Error(t, "Frames: " + std::to_string(m_.num_frames) + " frames of " +
                          std::to_string(m_.num_channels) + " values cannot fit in the file");
    }
    m_.values.resize(n);
    for (size_t i = 0; i < n; ++i) {
      if (!tok_.Next(&t)) {
        return Error(t, "motion data ends in frame " + std::to_string(i / m_.num_channels) +
                            " of " + std::to_string(m_.num_frames) + " (" +
                            std::to_string(m_.num_channels) + " values per frame)");
      }
      if (!ParseDouble(t.text, &m_.values[i])) {
        return Error(t, "bad number '" + std::string(t.text) + "' in frame " +
                            std::to_string(i / m_.num_channels));
      }
    }
    if (tok_.Next(&t)) {
      return Error(t, "more motion values than " + std::to_string(m_.num_frames) +
                          " frames of " + std::to_string(m_.num_channels));
    }
    return std::move(m_);
  }

 private:
  Status Error(const Token& t, const std::string& msg) const {
    return InvalidArgumentError(name_ + ":" + std::to_string(t.line ? t.line : tok_.line()) +
                                ": " + msg);
  }

  Status ExpectOffset(BvhJoint* j) {
    Token t;
    if (!tok_.Next(&t) || t.text != "OFFSET") return Error(t, "expected 'OFFSET'");
    for (int i = 0; i < 3; ++i) {
      if (!tok_.Next(&t) || !ParseDouble(t.text, &j->offset[i])) {
        return Error(t, "expected 3 numbers after OFFSET");
      }
    }
    return OkStatus();
  }

  Status ParseJoint(int parent, bool end_site) {
    Token t;
    // Real skeletons nest ~30 deep; the cap keeps a hostile file from blowing the stack.
    if (++depth_ > 256) return Error(t, "joints nested more than 256 deep");
    struct DepthGuard {
      int* d;
      ~DepthGuard() { --*d; }
    } guard{&depth_};
    BvhJoint j;
    j.parent = parent;
    j.end_site = end_site;
    if (end_site) {
      if (!tok_.Next(&t) || t.text != "Site") return Error(t, "expected 'Site' after 'End'");
      j.name = m_.joints[parent].name + "_end";
    } else {
      if (!tok_.Next(&t) || t.text == "{") return Error(t, "expected a joint name");
      j.name = std::string(t.text);
    }
    if (!tok_.Next(&t) || t.text != "{") return Error(t, "expected '{' after " + j.name);
    VOXCAP_RETURN_IF_ERROR(ExpectOffset(&j));
    const int index = static_cast<int>(m_.joints.size());
    if (!end_site) {
      if (!tok_.Next(&t) || t.text != "CHANNELS") return Error(t, "expected 'CHANNELS'");
      double n = 0;
      if (!tok_.Next(&t) || !ParseDouble(t.text, &n) || n < 0 || n > 6 || n != std::floor(n)) {
        return Error(t, "expected a channel count 0..6");
      }
      for (int i = 0; i < static_cast<int>(n); ++i) {
        if (!tok_.Next(&t)) return Error(t, "file ends inside CHANNELS");
        static const std::pair<std::string_view, BvhChannel> kNames[] = {
            {"Xposition", BvhChannel::kXposition}, {"Yposition", BvhChannel::kYposition},
            {"Zposition", BvhChannel::kZposition}, {"Xrotation", BvhChannel::kXrotation},
            {"Yrotation", BvhChannel::kYrotation}, {"Zrotation", BvhChannel::kZrotation}};
        bool found = false;
        for (const auto& [s, c] : kNames) {
          if (t.text == s) {
            j.channels.push_back(c);
            found = true;
          }
        }
        if (!found) return Error(t, "unknown channel '" + std::string(t.text) + "'");
      }
      j.first_channel = m_.num_channels;
      m_.num_channels += static_cast<int>(j.channels.size());
    }
    m_.joints.push_back(std::move(j));
    if (m_.joints.size() > 10000) return Error(t, "more than 10000 joints");
    while (true) {
      if (!tok_.Next(&t)) return Error(t, "file ends inside joint '" + m_.joints[index].name + "'");
      if (t.text == "}") return OkStatus();
      if (end_site) return Error(t, "expected '}' to close End Site");
      if (t.text == "JOINT") {
        VOXCAP_RETURN_IF_ERROR(ParseJoint(index, false));
      } else if (t.text == "End") {
        VOXCAP_RETURN_IF_ERROR(ParseJoint(index, true));
      } else {
        return Error(t, "expected 'JOINT', 'End Site' or '}', got '" + std::string(t.text) + "'");
      }
    }
  }

  Tokenizer tok_;
  std::string name_;
  BvhMotion m_;
  size_t text_size_ = 0;
  int depth_ = 0;
};

}  // namespace

int BvhMotion::FindJoint(const std::string& name) const {
  for (size_t i = 0; i < joints.size(); ++i) {
    if (joints[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

void BvhMotion::ForwardKinematics(int frame, std::vector<Eigen::Vector3d>* positions) const {
  const double* v = values.data() + static_cast<size_t>(frame) * num_channels;
  std::vector<Eigen::Isometry3d> global(joints.size());
  positions->resize(joints.size());
  constexpr double kDeg = M_PI / 180.0;
  for (size_t i = 0; i < joints.size(); ++i) {
    const BvhJoint& j = joints[i];
    Eigen::Isometry3d local = Eigen::Isometry3d::Identity();
    Eigen::Vector3d translation = j.offset;
    bool has_position = false;
    Eigen::Vector3d position = Eigen::Vector3d::Zero();
    Eigen::Matrix3d rot = Eigen::Matrix3d::Identity();
    for (size_t c = 0; c < j.channels.size(); ++c) {
      const double x = v[j.first_channel + c];
      switch (j.channels[c]) {
        case BvhChannel::kXposition: position.x() = x; has_position = true; break;
        case BvhChannel::kYposition: position.y() = x; has_position = true; break;
        case BvhChannel::kZposition: position.z() = x; has_position = true; break;
        case BvhChannel::kXrotation:
          rot = rot * Eigen::AngleAxisd(x * kDeg, Eigen::Vector3d::UnitX()).toRotationMatrix();
          break;
        case BvhChannel::kYrotation:
          rot = rot * Eigen::AngleAxisd(x * kDeg, Eigen::Vector3d::UnitY()).toRotationMatrix();
          break;
        case BvhChannel::kZrotation:
          rot = rot * Eigen::AngleAxisd(x * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
          break;
      }
    }
    if (has_position) translation = position;
    local.translation() = translation;
    local.linear() = rot;
    global[i] = j.parent < 0 ? local : global[j.parent] * local;
    (*positions)[i] = global[i].translation();
  }
}

StatusOr<BvhMotion> ParseBvh(const std::string& text, const std::string& name) {
  return Parser(text, name).Parse();
}

StatusOr<BvhMotion> ReadBvh(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError(path + ": cannot open BVH file");
  std::stringstream ss;
  ss << in.rdbuf();
  return ParseBvh(ss.str(), path);
}

}  // namespace voxcap
