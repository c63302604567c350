#include "pipeline/geometry/rig.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/persistence.hpp>
#include <tinyxml2.h>
#include <yaml-cpp/yaml.h>

#include <nlohmann/json.hpp>

#include "core/text.h"

namespace voxcap {
namespace {

// Reads a numeric matrix stored either as an OpenCV matrix node (rows/cols/data)
// or as a plain sequence (flat or nested). `field` names it in errors.
// YAML's non-finite floats (.nan, .inf, -.inf and their spellings), which
// reach OpenCV's JSON reader as text.
bool IsNonFinite(const std::string& t) {
  std::string l;
  for (char c : t) l += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return l == ".nan" || l == ".inf" || l == "-.inf" || l == "+.inf" || l == "nan" || l == "inf" || l == "-inf";
}

StatusOr<Eigen::MatrixXd> ReadMatrix(const cv::FileNode& node, int rows, int cols,
                                     const std::string& field) {
  if (node.empty() || node.isNone()) return InvalidArgumentError(field + ": missing");
  std::vector<double> values;
  int got_rows = -1, got_cols = -1;
  cv::FileNode data = node;
  if (node.isMap()) {
    data = node["data"];
    if (data.empty()) return InvalidArgumentError(field + ": matrix has no 'data'");
    if (!node["rows"].isInt() || !node["cols"].isInt()) {
      return InvalidArgumentError(field + ": matrix needs integer 'rows' and 'cols'");
    }
    got_rows = static_cast<int>(node["rows"]);
    got_cols = static_cast<int>(node["cols"]);
  }
  auto push = [&](const cv::FileNode& v) -> Status {
    if (v.isString() && IsNonFinite(static_cast<std::string>(v))) {
      return InvalidArgumentError(field + ": contains NaN or infinity");
    }
    if (!v.isReal() && !v.isInt()) {
      return InvalidArgumentError(field + ": element is not a number");
    }
    values.push_back(static_cast<double>(v));
    return OkStatus();
  };
  if (data.isSeq()) {
    int nested_rows = 0;
    for (const cv::FileNode& v : data) {
      if (v.isSeq()) {
        ++nested_rows;
        for (const cv::FileNode& w : v) VOXCAP_RETURN_IF_ERROR(push(w));
      } else {
        VOXCAP_RETURN_IF_ERROR(push(v));
      }
    }
    if (got_rows < 0 && nested_rows > 0) {
      got_rows = nested_rows;
      got_cols = static_cast<int>(values.size()) / nested_rows;
    }
  } else {
    VOXCAP_RETURN_IF_ERROR(push(data));
  }
  const int n = static_cast<int>(values.size());
  if (got_rows < 0) {
    // Flat sequence: accept exactly rows*cols values (vectors may be either orientation).
    got_rows = rows;
    got_cols = n / std::max(rows, 1);
    if (n != rows * cols) got_cols = -1;
  }
  const bool vector_ok = (rows == 1 || cols == 1) && got_rows * got_cols == rows * cols &&
                         (got_rows == 1 || got_cols == 1);
  if (!((got_rows == rows && got_cols == cols) || vector_ok) || n != rows * cols) {
    std::ostringstream msg;
    msg << field << ": expected " << rows << "x" << cols << " matrix, got ";
    if (got_cols < 0) {
      msg << n << " values";
    } else {
      msg << got_rows << "x" << got_cols << " (" << n << " values)";
    }
    return InvalidArgumentError(msg.str());
  }
  Eigen::MatrixXd m(rows, cols);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) m(r, c) = values[r * cols + c];
  }
  if (!m.allFinite()) return InvalidArgumentError(field + ": contains NaN or infinity");
  return m;
}

StatusOr<std::vector<double>> ReadDistortion(const cv::FileNode& node, const std::string& field) {
  if (node.empty() || node.isNone()) return std::vector<double>(5, 0.0);  // no distortion
  cv::FileNode data = node.isMap() ? node["data"] : node;
  std::vector<double> values;
  if (data.isSeq()) {
    for (const cv::FileNode& v : data) {
      if (v.isString() && IsNonFinite(static_cast<std::string>(v))) {
        return InvalidArgumentError(field + ": contains NaN or infinity");
      }
      if (!v.isReal() && !v.isInt()) return InvalidArgumentError(field + ": element is not a number");
      values.push_back(static_cast<double>(v));
    }
  }
  if (values.size() != 4 && values.size() != 5 && values.size() != 8 && values.size() != 12 &&
      values.size() != 14) {
    return InvalidArgumentError(field + ": expected 4 or 5 coefficients (k1 k2 p1 p2 [k3]), got " +
                                std::to_string(values.size()));
  }
  for (size_t i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i])) return InvalidArgumentError(field + ": contains NaN or infinity");
    if (i >= 5 && values[i] != 0) {
      return InvalidArgumentError(field +
                                  ": rational/thin-prism/tilt terms (beyond k3) are not supported");
    }
  }
  values.resize(5, 0.0);
  return values;
}

const char* FirstPresent(const cv::FileNode& parent, std::initializer_list<const char*> names) {
  for (const char* n : names) {
    if (!parent[n].empty() && !parent[n].isNone()) return n;
  }
  return nullptr;
}

// Reads intrinsics + extrinsics of one camera node. `where` is the prefix for errors.
StatusOr<Camera> ReadCameraNode(const cv::FileNode& node, const std::string& where,
                                double translation_unit_m) {
  Camera cam;
  const char* k_name = FirstPresent(node, {"camera_matrix", "CameraMatrix", "K", "mtx"});
  if (!k_name) return InvalidArgumentError(where + "camera_matrix: missing");
  VOXCAP_ASSIGN_OR_RETURN(Eigen::MatrixXd k,
                          ReadMatrix(node[k_name], 3, 3, where + k_name));
  if (k(1, 0) != 0 || k(2, 0) != 0 || k(2, 1) != 0 || k(2, 2) != 1) {
    return InvalidArgumentError(where + k_name + ": last row must be [0 0 1] and K(1,0) = 0");
  }
  cam.SetK(k);
  const char* d_name =
      FirstPresent(node, {"distortion_coefficients", "DistortionCoeffs", "D", "dist"});
  if (d_name) {
    VOXCAP_ASSIGN_OR_RETURN(std::vector<double> d, ReadDistortion(node[d_name], where + d_name));
    for (int i = 0; i < 5; ++i) cam.dist[i] = d[i];
  }

  Eigen::Matrix3d r;
  if (const char* rm = FirstPresent(node, {"rotation_matrix", "R", "Rotation_matrix"})) {
    VOXCAP_ASSIGN_OR_RETURN(Eigen::MatrixXd m, ReadMatrix(node[rm], 3, 3, where + rm));
    r = m;
  } else if (const char* rv = FirstPresent(
                 node, {"rotation_vector", "rotation_vectors", "rvec", "Rotation"})) {
    // "Rotation" in some tools holds a 3x3 matrix, elsewhere a Rodrigues vector.
    StatusOr<Eigen::MatrixXd> vec = ReadMatrix(node[rv], 3, 1, where + rv);
    if (!vec.ok()) {
      StatusOr<Eigen::MatrixXd> mat = ReadMatrix(node[rv], 3, 3, where + rv);
      if (!mat.ok()) return vec.status();
      r = *mat;
    } else {
      cv::Mat rvec = (cv::Mat_<double>(3, 1) << (*vec)(0), (*vec)(1), (*vec)(2));
      cv::Mat rmat;
      cv::Rodrigues(rvec, rmat);
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) r(i, j) = rmat.at<double>(i, j);
    }
  } else {
    return InvalidArgumentError(where +
                                "rotation_matrix: missing (also looked for rotation_vector, "
                                "rotation_vectors, rvec)");
  }
  const char* t_name =
      FirstPresent(node, {"translation_vector", "translation_vectors", "tvec", "T", "Translation"});
  if (!t_name) {
    return InvalidArgumentError(where +
                                "translation_vector: missing (also looked for "
                                "translation_vectors, tvec)");
  }
  VOXCAP_ASSIGN_OR_RETURN(Eigen::MatrixXd t, ReadMatrix(node[t_name], 3, 1, where + t_name));
  cam.cam_from_world.linear() = r;
  cam.cam_from_world.translation() = Eigen::Vector3d(t(0), t(1), t(2)) * translation_unit_m;

  // Read as numbers and range-checked before narrowing: OpenCV's int read
  // wraps 99999999999 to 1215752191.
  for (auto [key, dst] : {std::pair<const char*, int*>{"image_width", &cam.width},
                          std::pair<const char*, int*>{"image_height", &cam.height}}) {
    const cv::FileNode n = node[key];
    if (n.empty() || n.isNone()) continue;
    if (!n.isInt() && !n.isReal()) return InvalidArgumentError(where + key + ": not a number");
    const double v = static_cast<double>(n);
    if (!(v >= 1 && v <= kMaxCameraSide) || v != std::floor(v)) {
      return InvalidArgumentError(where + key + ": must be a whole number from 1 to " +
                                  std::to_string(kMaxCameraSide));
    }
    *dst = static_cast<int>(v);
  }
  if (!node["name"].empty()) {
    if (!node["name"].isString()) return InvalidArgumentError(where + "name: not a string");
    cam.name = static_cast<std::string>(node["name"]);
    if (std::string bad = CheckName(cam.name, kMaxCameraNameBytes); !bad.empty()) {
      return InvalidArgumentError(where + "name: " + bad);
    }
  }
  return cam;
}

void WriteMatrix(cv::FileStorage& fs, const std::string& key, const Eigen::MatrixXd& m) {
  cv::Mat mat(static_cast<int>(m.rows()), static_cast<int>(m.cols()), CV_64F);
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) mat.at<double>(r, c) = m(r, c);
  fs << key << mat;
}

int FormatFlag(const std::string& hint) {
  std::string ext = hint;
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".json") return cv::FileStorage::FORMAT_JSON;
  if (ext == ".xml") return cv::FileStorage::FORMAT_XML;
  if (ext == ".yaml" || ext == ".yml") return cv::FileStorage::FORMAT_YAML;
  return -1;
}

StatusOr<Rig> ParseRigStorage(cv::FileStorage& fs, const std::string& name) {
  Rig rig;
  const std::string pre = name + ": ";
  double unit = 1.0;
  if (!fs["translation_unit_m"].empty()) unit = static_cast<double>(fs["translation_unit_m"]);
  if (!(unit > 0) || !std::isfinite(unit)) {
    return InvalidArgumentError(pre + "translation_unit_m: must be a positive number");
  }
  cv::FileNode cams = fs["cameras"];
  if (cams.empty() || cams.isNone()) {
    // A single-camera OpenCV calibration file is a one-camera rig.
    if (!fs["camera_matrix"].empty()) {
      VOXCAP_ASSIGN_OR_RETURN(Camera cam, ReadCameraNode(fs.root(), pre, unit));
      if (cam.name.empty()) cam.name = "cam0";  // as in a list (found by rig_fuzz's round trip)
      rig.cameras.push_back(std::move(cam));
    } else {
      return InvalidArgumentError(pre + "cameras: missing");
    }
  } else {
    if (!cams.isSeq()) return InvalidArgumentError(pre + "cameras: must be a sequence");
    int i = 0;
    for (const cv::FileNode& c : cams) {
      const std::string where = pre + "cameras[" + std::to_string(i) + "].";
      VOXCAP_ASSIGN_OR_RETURN(Camera cam, ReadCameraNode(c, where, unit));
      if (cam.name.empty()) cam.name = "cam" + std::to_string(i);
      rig.cameras.push_back(std::move(cam));
      ++i;
    }
  }
  std::set<std::string> names;
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    Status s = rig.cameras[i].Check();
    if (!s.ok()) {
      return s.WithPrefix(name + ": cameras[" + std::to_string(i) + "] (" + rig.cameras[i].name +
                          ")");
    }
    if (!names.insert(rig.cameras[i].name).second) {
      return InvalidArgumentError(pre + "cameras[" + std::to_string(i) + "].name: " +
                                  Printable(rig.cameras[i].name) + " names two cameras");
    }
  }
  cv::FileNode vol = fs["volume"];
  if (!vol.empty() && !vol.isNone()) {
    Volume v;
    VOXCAP_ASSIGN_OR_RETURN(Eigen::MatrixXd mc,
                            ReadMatrix(vol["min_corner"], 3, 1, pre + "volume.min_corner"));
    v.min_corner = Eigen::Vector3d(mc(0), mc(1), mc(2));
    if (!vol["voxel_size"].isReal() && !vol["voxel_size"].isInt()) {
      return InvalidArgumentError(pre + "volume.voxel_size: missing or not a number");
    }
    v.voxel_size = static_cast<double>(vol["voxel_size"]);
    VOXCAP_ASSIGN_OR_RETURN(Eigen::MatrixXd d, ReadMatrix(vol["dims"], 3, 1, pre + "volume.dims"));
    for (int i = 0; i < 3; ++i) {
      if (d(i) != std::floor(d(i)) || !DoubleToInt(d(i), 1, 1000000, &v.dims[i])) {
        return InvalidArgumentError(pre + "volume.dims: must be whole numbers 1..1000000");
      }
    }
    Status s = v.Check();
    if (!s.ok()) return s.WithPrefix(name);
    rig.volume = v;
  }
  if (rig.cameras.empty()) return InvalidArgumentError(pre + "cameras: the rig has no cameras");
  return rig;
}

// OpenCV's message minus its source location. (OpenCV reads only the
// canonical one-line JSON, so its line numbers say nothing about the
// client's document; yaml-cpp and nlohmann report those.)
std::string CvParseMessage(const cv::Exception& e) { return e.err; }

// OpenCV 4.6's XML FileStorage reader crashes (SIGSEGV) on some corrupt
// documents, found by the fuzz test in rig_test. XML is therefore parsed with
// tinyxml2 and re-expressed as the equivalent OpenCV YAML, whose reader
// survives the same fuzzing; fields are then read by one code path.
bool ParseNumberList(const char* text, std::vector<double>* out) {
  out->clear();
  const char* p = text;
  while (*p) {
    while (*p && std::isspace(static_cast<unsigned char>(*p))) ++p;
    if (!*p) break;
    char* end = nullptr;
    const double v = std::strtod(p, &end);
    if (end == p) return false;
    if (*end && !std::isspace(static_cast<unsigned char>(*end))) return false;
    out->push_back(v);
    p = end;
  }
  return !out->empty();
}

std::string YamlNumber(double v) {
  if (std::isnan(v)) return ".nan";
  if (std::isinf(v)) return v > 0 ? ".inf" : "-.inf";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

std::string YamlString(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    if (static_cast<unsigned char>(c) < 0x20) continue;
    out += c;
  }
  return out + "\"";
}

Status XmlToYaml(const tinyxml2::XMLElement* e, int depth, bool force_list, std::string* out) {
  if (depth > 64) return InvalidArgumentError("XML nested more than 64 deep");
  const tinyxml2::XMLElement* child = e->FirstChildElement();
  if (!child) {
    const char* text = e->GetText() ? e->GetText() : "";
    std::vector<double> nums;
    if (ParseNumberList(text, &nums)) {
      if (nums.size() == 1 && !force_list) {
        *out += YamlNumber(nums[0]);
      } else {
        *out += "[";
        for (size_t i = 0; i < nums.size(); ++i) *out += (i ? ", " : "") + YamlNumber(nums[i]);
        *out += "]";
      }
    } else {
      std::string t = text;
      const size_t a = t.find_first_not_of(" \t\r\n"), b = t.find_last_not_of(" \t\r\n");
      t = a == std::string::npos ? "" : t.substr(a, b - a + 1);
      if (t.size() >= 2 && t.front() == '"' && t.back() == '"') t = t.substr(1, t.size() - 2);
      *out += YamlString(t);
    }
    return OkStatus();
  }
  bool all_items = true;
  for (const auto* c = child; c; c = c->NextSiblingElement()) all_items &= std::string(c->Name()) == "_";
  *out += all_items ? "[" : "{";
  bool first = true;
  for (const auto* c = child; c; c = c->NextSiblingElement()) {
    if (!first) *out += ", ";
    first = false;
    if (!all_items) *out += std::string(c->Name()) + ": ";
    VOXCAP_RETURN_IF_ERROR(XmlToYaml(c, depth + 1, std::string(c->Name()) == "data", out));
  }
  *out += all_items ? "]" : "}";
  return OkStatus();
}

StatusOr<std::string> XmlDocumentToYaml(const std::string& text, const std::string& name) {
  tinyxml2::XMLDocument doc;
  if (doc.Parse(text.data(), text.size()) != tinyxml2::XML_SUCCESS) {
    return InvalidArgumentError(name + ": parse error: " + std::string(doc.ErrorStr()));
  }
  const tinyxml2::XMLElement* root = doc.RootElement();
  if (!root || std::string(root->Name()) != "opencv_storage") {
    return InvalidArgumentError(name + ": parse error: the root element must be <opencv_storage>");
  }
  std::string yaml = "%YAML:1.0\n---\n";
  for (const auto* c = root->FirstChildElement(); c; c = c->NextSiblingElement()) {
    yaml += std::string(c->Name()) + ": ";
    Status s = XmlToYaml(c, 1, false, &yaml);
    if (!s.ok()) return s.WithPrefix(name);
    yaml += "\n";
  }
  return yaml;
}

// True when a YAML line is indented less than the document's first content
// line (invalid YAML: nothing may sit left of the root mapping). OpenCV 4.6's
// YAML reader loops forever on some such documents ("  s: 3\nx: --\n"), so
// they are refused before it sees them. Comments, directives and document
// markers are not content.
bool DedentsBelowRoot(const std::string& text) {
  int root = -1;
  size_t i = 0;
  while (i < text.size()) {
    const size_t eol = std::min(text.find('\n', i), text.size());
    size_t col = i;
    while (col < eol && (text[col] == ' ' || text[col] == '\t')) ++col;
    const bool content = col < eol && text[col] != '#' && text[col] != '\r' &&
                         !(col == i && (text[col] == '%' || text.compare(col, 3, "---") == 0 ||
                                        text.compare(col, 3, "...") == 0));
    if (content) {
      const int indent = static_cast<int>(col - i);
      if (root < 0) root = indent;
      else if (indent < root) return true;
    }
    i = eol + 1;
  }
  return false;
}

// OpenCV 4.6's YAML and JSON readers crash or loop forever on some corrupt
// documents (a NUL byte, a dedent below the root, an unterminated flow at the
// end of a line of dashes: all found by rig_fuzz). So no client document
// reaches them: YAML is parsed by yaml-cpp and JSON by nlohmann::json, and
// OpenCV reads only the canonical JSON written back from that tree, with
// "!!opencv-matrix" nodes as OpenCV's JSON form of a matrix (type_id).
nlohmann::json YamlToJson(const YAML::Node& n) {
  switch (n.Type()) {
    case YAML::NodeType::Map: {
      nlohmann::json out = nlohmann::json::object();
      if (n.Tag().find("opencv-matrix") != std::string::npos) out["type_id"] = "opencv-matrix";
      for (const auto& kv : n) out[kv.first.Scalar()] = YamlToJson(kv.second);
      return out;
    }
    case YAML::NodeType::Sequence: {
      nlohmann::json out = nlohmann::json::array();
      for (const auto& v : n) out.push_back(YamlToJson(v));
      return out;
    }
    case YAML::NodeType::Scalar: {
      const std::string& t = n.Scalar();
      if (n.Tag() != "!" && !t.empty()) {  // plain scalars may be numbers; quoted ones stay text
        char* end = nullptr;
        errno = 0;
        const long long i = std::strtoll(t.c_str(), &end, 10);
        if (*end == '\0' && errno == 0) return i;
        const double d = std::strtod(t.c_str(), &end);
        if (*end == '\0' && std::isfinite(d)) return d;
      }
      return t;
    }
    default:
      return nullptr;
  }
}

// The document as canonical JSON text for OpenCV's reader.
StatusOr<std::string> CanonicalJson(const std::string& doc, int fmt, const std::string& name) {
  nlohmann::json tree;
  if (fmt == cv::FileStorage::FORMAT_JSON) {
    tree = nlohmann::json::parse(doc, nullptr, false);
    if (tree.is_discarded()) return InvalidArgumentError(name + ": parse error: not valid JSON");
  } else {
    // OpenCV writes "%YAML:1.0", which is not YAML: directives are dropped.
    size_t start = 0;
    while (start < doc.size() && doc[start] == '%') {
      const size_t eol = doc.find('\n', start);
      start = eol == std::string::npos ? doc.size() : eol + 1;
    }
    const int skipped = static_cast<int>(std::count(doc.begin(), doc.begin() + static_cast<long>(start), '\n'));
    try {
      tree = YamlToJson(YAML::Load(doc.substr(start)));
    } catch (const YAML::Exception& e) {
      return InvalidArgumentError(name + ": parse error: " + e.msg + " (line " +
                                  std::to_string(e.mark.line + 1 + skipped) + ")");
    }
  }
  if (!tree.is_object()) return InvalidArgumentError(name + ": the document must be a mapping");
  return tree.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

// What OpenCV's in-memory readers cannot take: a NUL byte (the text is read
// as a C string; one inside crashed the reader), a YAML line left of the
// root (see above) and deep nesting (they recurse once per level: 60,000
// levels overflow the stack).
Status CheckDocument(const std::string& text, int fmt, const std::string& name) {
  if (text.find('\0') != std::string::npos) {
    return InvalidArgumentError(name + ": holds a NUL byte (not a text document)");
  }
  if (fmt == cv::FileStorage::FORMAT_YAML && DedentsBelowRoot(text)) {
    return InvalidArgumentError(name + ": a line is indented less than the first one (not valid YAML)");
  }
  if (fmt != cv::FileStorage::FORMAT_XML) {  // XML: tinyxml2's own depth limit
    if (const int depth = NestingDepth(text); depth > kMaxRigDepth) {
      return InvalidArgumentError(name + ": nested " + std::to_string(depth) + " deep (at most " +
                                  std::to_string(kMaxRigDepth) + ")");
    }
  }
  return OkStatus();
}

}  // namespace

Status Rig::Check() const {
  if (cameras.empty()) return InvalidArgumentError("cameras: the rig has no cameras");
  for (size_t i = 0; i < cameras.size(); ++i) {
    Status s = cameras[i].Check();
    if (!s.ok()) return s.WithPrefix("cameras[" + std::to_string(i) + "]");
  }
  if (volume) return volume->Check();
  return OkStatus();
}

StatusOr<Rig> ParseRig(const std::string& text, const std::string& format_hint,
                       const std::string& name) {
  const int fmt = FormatFlag(format_hint);
  if (fmt < 0) {
    return InvalidArgumentError(name + ": unknown rig format '" + format_hint +
                                "' (use .yaml, .yml, .json or .xml)");
  }
  VOXCAP_RETURN_IF_ERROR(CheckDocument(text, fmt, name));
  // OpenCV's YAML reader insists on a "%YAML" directive; hand-written files often
  // lack it, so add one (and report line numbers of the original text).
  std::string doc = text;
  int read_fmt = fmt;
  if (fmt == cv::FileStorage::FORMAT_XML) {
    VOXCAP_ASSIGN_OR_RETURN(doc, XmlDocumentToYaml(text, name));
    read_fmt = cv::FileStorage::FORMAT_YAML;
  }
  VOXCAP_ASSIGN_OR_RETURN(doc, CanonicalJson(doc, read_fmt, name));
  try {
    cv::FileStorage fs(doc, cv::FileStorage::READ | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_JSON);
    if (!fs.isOpened()) return InvalidArgumentError(name + ": not a readable rig document");
    return ParseRigStorage(fs, name);
  } catch (const cv::Exception& e) {
    return InvalidArgumentError(name + ": parse error: " + CvParseMessage(e));
  } catch (const std::exception& e) {
    // OpenCV's parsers can also throw standard exceptions on corrupt input
    // (seen: std::length_error from a mangled string); input never escapes as one.
    return InvalidArgumentError(name + ": parse error: " + e.what());
  }
}

StatusOr<Rig> ReadRig(const std::string& path) {
  // A rig file is small text: a device or FIFO (or a huge file) named as one
  // would never finish reading.
  std::error_code ec;
  if (std::filesystem::exists(path, ec) && !std::filesystem::is_regular_file(path, ec)) {
    return InvalidArgumentError(path + ": not a regular file");
  }
  if (std::filesystem::file_size(path, ec) > (uintmax_t{64} << 20) && !ec) {
    return InvalidArgumentError(path + ": larger than 64 MiB, not a rig file");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError(path + ": cannot open rig file");
  std::stringstream ss;
  ss << in.rdbuf();
  return ParseRig(ss.str(), std::filesystem::path(path).extension().string(), path);
}

StatusOr<std::string> SerializeRig(const Rig& rig, const std::string& format_hint) {
  const int fmt = FormatFlag(format_hint);
  if (fmt < 0) return InvalidArgumentError("unknown rig format '" + format_hint + "'");
  VOXCAP_RETURN_IF_ERROR(rig.Check());
  try {
    cv::FileStorage fs(format_hint, cv::FileStorage::WRITE | cv::FileStorage::MEMORY | fmt);
    fs << "voxcap_rig_version" << 1;
    fs << "translation_unit_m" << 1.0;
    fs << "cameras" << "[";
    for (const Camera& c : rig.cameras) {
      fs << "{";
      fs << "name" << c.name;
      fs << "image_width" << c.width << "image_height" << c.height;
      WriteMatrix(fs, "camera_matrix", c.K());
      Eigen::MatrixXd d(1, 5);
      for (int i = 0; i < 5; ++i) d(0, i) = c.dist[i];
      WriteMatrix(fs, "distortion_coefficients", d);
      WriteMatrix(fs, "rotation_matrix", c.cam_from_world.linear());
      WriteMatrix(fs, "translation_vector", Eigen::MatrixXd(c.cam_from_world.translation()));
      fs << "}";
    }
    fs << "]";
    if (rig.volume) {
      const Volume& v = *rig.volume;
      fs << "volume" << "{";
      fs << "min_corner" << std::vector<double>{v.min_corner.x(), v.min_corner.y(),
                                                 v.min_corner.z()};
      fs << "voxel_size" << v.voxel_size;
      fs << "dims" << std::vector<int>{v.dims.x(), v.dims.y(), v.dims.z()};
      fs << "}";
    }
    return fs.releaseAndGetString();
  } catch (const cv::Exception& e) {
    return InternalError("writing rig: " + e.err);
  }
}

Status WriteRig(const Rig& rig, const std::string& path) {
  VOXCAP_ASSIGN_OR_RETURN(std::string text,
                          SerializeRig(rig, std::filesystem::path(path).extension().string()));
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return UnavailableError(path + ": cannot write rig file");
    out << text;
    if (!out.flush()) return UnavailableError(path + ": write failed");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);  // atomic replace: a crash never leaves half a rig
  if (ec) return UnavailableError(path + ": " + ec.message());
  return OkStatus();
}

StatusOr<Camera> ReadOpenCvCameraFile(const std::string& path, const CameraFileOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError(path + ": cannot open camera file");
  std::stringstream ss;
  ss << in.rdbuf();
  std::string doc = ss.str();
  std::string ext = std::filesystem::path(path).extension().string();
  if (FormatFlag(ext) < 0) ext = ".xml";  // OpenCV's calibration tools default to XML
  VOXCAP_RETURN_IF_ERROR(CheckDocument(doc, FormatFlag(ext), path));
  if (FormatFlag(ext) == cv::FileStorage::FORMAT_XML) {
    VOXCAP_ASSIGN_OR_RETURN(doc, XmlDocumentToYaml(doc, path));
    ext = ".yaml";
  }
  VOXCAP_ASSIGN_OR_RETURN(doc, CanonicalJson(doc, FormatFlag(ext), path));
  try {
    cv::FileStorage fs(doc, cv::FileStorage::READ | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_JSON);
    if (!fs.isOpened()) return InvalidArgumentError(path + ": not a readable OpenCV file");
    VOXCAP_ASSIGN_OR_RETURN(Camera cam,
                            ReadCameraNode(fs.root(), path + ": ", options.translation_unit_m));
    if (cam.width == 0) cam.width = options.width;
    if (cam.height == 0) cam.height = options.height;
    if (!options.name.empty()) cam.name = options.name;
    Status s = cam.Check();
    if (!s.ok()) return s.WithPrefix(path);
    return cam;
  } catch (const cv::Exception& e) {
    return InvalidArgumentError(path + ": parse error: " + CvParseMessage(e));
  } catch (const std::exception& e) {
    return InvalidArgumentError(path + ": parse error: " + e.what());
  }
}

StatusOr<Volume> VolumeSeenByAllCameras(const Rig& rig, double voxel_m, double height_m,
                                        double search_m) {
  if (rig.cameras.empty()) return InvalidArgumentError("volume: the rig has no cameras");
  if (!(voxel_m > 0) || !(height_m > 0) || !(search_m > 0)) {
    return InvalidArgumentError("volume: voxel size, height and search radius must be positive");
  }
  Eigen::Vector2d lo(1e9, 1e9), hi(-1e9, -1e9);
  std::vector<double> folds;
  for (const Camera& c : rig.cameras) folds.push_back(c.FoldRadius2());
  for (double x = -search_m; x <= search_m; x += 0.05) {
    for (double y = -search_m; y <= search_m; y += 0.05) {
      bool all = true;
      for (double z : {0.0, 1.0}) {
        for (size_t i = 0; i < rig.cameras.size() && all; ++i) {
          Eigen::Vector2d px;
          all = rig.cameras[i].ProjectInView(Eigen::Vector3d(x, y, z), folds[i], &px);
        }
      }
      if (all) lo = lo.cwiseMin(Eigen::Vector2d(x, y)), hi = hi.cwiseMax(Eigen::Vector2d(x, y));
    }
  }
  if (lo.x() > hi.x()) {
    return FailedPreconditionError("volume: no floor point within " + std::to_string(search_m) +
                                   " m of the origin is seen by every camera");
  }
  Volume v;
  v.min_corner = Eigen::Vector3d(lo.x(), lo.y(), 0);
  v.voxel_size = voxel_m;
  const Eigen::Vector3d cells(std::floor((hi.x() - lo.x()) / voxel_m) + 1,
                              std::floor((hi.y() - lo.y()) / voxel_m) + 1, std::floor(height_m / voxel_m));
  for (int i = 0; i < 3; ++i) {
    if (!DoubleToInt(cells[i], 1, 1000000, &v.dims[i])) {
      return InvalidArgumentError("volume: " + std::to_string(voxel_m) + " m voxels give " +
                                  std::to_string(cells[i]) + " voxels along an axis (1..1000000)");
    }
  }
  VOXCAP_RETURN_IF_ERROR(v.Check());
  return v;
}

}  // namespace voxcap
