#include "server/http_message.h"

#include "server/log.h"

#include <charconv>
#include <climits>
#include <nlohmann/json.hpp>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/util/json_util.h>

#include "core/text.h"

namespace voxcap {

std::string ToJson(const google::protobuf::Message& m) {
  std::string out;
  google::protobuf::util::JsonPrintOptions o;
  o.preserve_proto_field_names = true;
  o.always_print_primitive_fields = true;
  static_cast<void>(google::protobuf::util::MessageToJsonString(m, &out, o));
  return out;
}

Status FromJson(const std::string& body, google::protobuf::Message* m) {
  if (body.empty()) return InvalidArgumentError("the request needs a JSON body");
  google::protobuf::util::JsonParseOptions o;
  o.ignore_unknown_fields = false;
  auto s = google::protobuf::util::JsonStringToMessage(body, m, o);
  if (!s.ok()) return InvalidArgumentError("request body: " + std::string(s.message()));
  return OkStatus();
}

std::string PercentDecode(std::string_view s, bool plus_is_space) {
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size()) {
      int v = 0;
      auto [p, ec] = std::from_chars(s.data() + i + 1, s.data() + i + 3, v, 16);
      if (ec == std::errc() && p == s.data() + i + 3) {
        out += static_cast<char>(v);
        i += 2;
        continue;
      }
    }
    out += (plus_is_space && s[i] == '+') ? ' ' : s[i];
  }
  return out;
}

Target ParseTarget(std::string_view t) {
  Target out;
  const size_t q = t.find('?');
  out.path = std::string(t.substr(0, q));
  std::string_view path = t.substr(0, q);
  size_t i = 0;
  while (i < path.size()) {
    const size_t j = path.find('/', i);
    const std::string_view seg = path.substr(i, j == std::string_view::npos ? path.npos : j - i);
    if (!seg.empty()) out.segments.push_back(PercentDecode(seg, false));
    if (j == std::string_view::npos) break;
    i = j + 1;
  }
  if (q != std::string_view::npos) {
    std::string_view qs = t.substr(q + 1);
    while (!qs.empty()) {
      const size_t amp = qs.find('&');
      const std::string_view kv = qs.substr(0, amp);
      const size_t eq = kv.find('=');
      out.query[PercentDecode(kv.substr(0, eq), true)] =
          eq == std::string_view::npos ? "" : PercentDecode(kv.substr(eq + 1), true);
      if (amp == std::string_view::npos) break;
      qs = qs.substr(amp + 1);
    }
  }
  return out;
}

StatusOr<int64_t> ParseInt(const std::string& name, const std::string& v) {
  int64_t out = 0;
  auto [p, ec] = std::from_chars(v.data(), v.data() + v.size(), out);
  if (ec != std::errc() || p != v.data() + v.size()) {
    return InvalidArgumentError(name + ": " + Printable(v) + " is not an integer");
  }
  return out;
}

StatusOr<int64_t> QueryInt(const Target& t, const std::string& name, int64_t fallback) {
  auto it = t.query.find(name);
  if (it == t.query.end() || it->second.empty()) return fallback;
  return ParseInt(name, it->second);
}

HttpResponse MakeResponse(int status, std::string body, const std::string& type,
                          const HttpRequest& req) {
  HttpResponse res{static_cast<http::status>(status), req.version()};
  res.set(http::field::server, "voxcap");
  res.set(http::field::content_type, type);
  res.keep_alive(req.keep_alive());
  if (req.method() == http::verb::head) {
    // The headers a GET would get, no body.
    res.content_length(body.size());
  } else {
    res.body() = std::move(body);
    res.prepare_payload();
  }
  return res;
}

HttpResponse JsonResponse(const google::protobuf::Message& m, const HttpRequest& req) {
  return MakeResponse(200, ToJson(m), "application/json", req);
}

HttpResponse ErrorResponse(const Status& s, const HttpRequest& req) {
  if (FailureLogged(s)) {  // the fields are built only when the line is written
    LogFailure("http_error", s,
               {{"method", std::string(req.method_string())}, {"target", std::string(req.target())}});
  }
  const std::string body =
      std::string("{\"error\":{\"code\":") + std::to_string(static_cast<int>(s.code())) +
      ",\"status\":\"" + StatusCodeName(s.code()) + "\",\"message\":" +
      // Messages quote client input through Printable; `replace` is the
      // second line: invalid UTF-8 can never make the encoder throw.
      nlohmann::json(s.message()).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) +
      "}}";
  return MakeResponse(HttpStatusFor(s.code()), body, "application/json", req);
}

Status QueryToMessage(const Target& t, google::protobuf::Message* m) {
  using google::protobuf::FieldDescriptor;
  const google::protobuf::Descriptor* d = m->GetDescriptor();
  const google::protobuf::Reflection* r = m->GetReflection();
  for (const auto& [key, value] : t.query) {
    const FieldDescriptor* f = d->FindFieldByName(key);
    if (!f || f->is_repeated() || key == "session_id") continue;
    if (f->cpp_type() == FieldDescriptor::CPPTYPE_STRING) {
      r->SetString(m, f, value);
      continue;
    }
    if (f->cpp_type() != FieldDescriptor::CPPTYPE_INT64 && f->cpp_type() != FieldDescriptor::CPPTYPE_INT32) continue;
    if (value.empty()) continue;  // as if not given
    VOXCAP_ASSIGN_OR_RETURN(int64_t v, ParseInt(key, value));
    if (f->cpp_type() == FieldDescriptor::CPPTYPE_INT64) {
      r->SetInt64(m, f, v);
    } else if (v < INT32_MIN || v > INT32_MAX) {
      return InvalidArgumentError(key + ": " + Printable(value) + " is out of range");
    } else {
      r->SetInt32(m, f, static_cast<int32_t>(v));
    }
  }
  return OkStatus();
}

HttpResponse MethodNotAllowed(const HttpRequest& req, const Target& t, const std::string& allow) {
  HttpResponse res =
      ErrorResponse(Status(StatusCode::kUnimplemented, Printable(std::string(req.method_string())) +
                                                           " is not allowed on " +
                                                           Printable(t.path) + " (" + allow + ")"),
                    req);
  res.result(http::status::method_not_allowed);
  res.set(http::field::allow, allow);
  return res;
}

int HttpStatusFor(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return 200;
    case StatusCode::kCancelled:
      return 499;
    case StatusCode::kInvalidArgument:
      return 400;
    case StatusCode::kOutOfRange:
      return 400;
    case StatusCode::kDeadlineExceeded:
      return 504;
    case StatusCode::kNotFound:
      return 404;
    case StatusCode::kAlreadyExists:
      return 409;
    case StatusCode::kPermissionDenied:
      return 403;
    case StatusCode::kUnauthenticated:
      return 401;
    case StatusCode::kResourceExhausted:
      return 429;
    case StatusCode::kFailedPrecondition:
      return 409;
    case StatusCode::kAborted:
      return 409;
    case StatusCode::kUnimplemented:
      return 501;
    case StatusCode::kUnavailable:
      return 503;
    default:
      return 500;
  }
}

}  // namespace voxcap
