// What the HTTP front end's pieces share (http_server.cc: the transport,
// http_api.cc: the REST routes): the request and response types, the parsed
// target, JSON <-> protobuf, and answers built the same way everywhere, so an
// error is always the same JSON shape and never carries raw client bytes.
#pragma once

#include <boost/beast/http.hpp>
#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include <google/protobuf/message.h>

#include "core/status.h"

namespace voxcap {

namespace http = boost::beast::http;
using HttpRequest = http::request<http::string_body>;
using HttpResponse = http::response<http::string_body>;

// A request target split: path segments percent-decoded one by one (so an
// encoded '/' stays inside its segment and '+' stays '+'), the query's
// keys and values decoded ('+' is a space there, as forms send it).
struct Target {
  std::vector<std::string> segments;
  std::map<std::string, std::string> query;
  std::string path;  // as sent, not decoded
};
Target ParseTarget(std::string_view target);
// %XX decoded; malformed escapes kept as they are. `plus_is_space` for queries.
std::string PercentDecode(std::string_view s, bool plus_is_space);

// Protobuf JSON with the .proto's field names and every field printed.
std::string ToJson(const google::protobuf::Message& m);
// INVALID_ARGUMENT for an empty body, bad JSON or unknown fields.
Status FromJson(const std::string& body, google::protobuf::Message* m);

// A whole decimal integer; INVALID_ARGUMENT naming `name` otherwise.
StatusOr<int64_t> ParseInt(const std::string& name, const std::string& v);
// The query parameter `name` as an integer; `fallback` when absent or empty.
StatusOr<int64_t> QueryInt(const Target& t, const std::string& name, int64_t fallback);

// Sets the fields of `m` named by the query's keys (integers and strings;
// "session_id" and keys that name no field are left alone), so a GET's
// query maps onto the gRPC request it mirrors. INVALID_ARGUMENT naming the
// key for a value that is not an integer, or out of its field's range.
Status QueryToMessage(const Target& t, google::protobuf::Message* m);

// HTTP status for a status code (INVALID_ARGUMENT -> 400, NOT_FOUND -> 404, ...).
int HttpStatusFor(StatusCode code);

// A response to `req` (its version and keep-alive; HEAD gets the headers only).
HttpResponse MakeResponse(int status, std::string body, const std::string& type,
                          const HttpRequest& req);
HttpResponse JsonResponse(const google::protobuf::Message& m, const HttpRequest& req);
// {"error": {"code", "status", "message"}} with the status code's HTTP status.
HttpResponse ErrorResponse(const Status& s, const HttpRequest& req);
// 405 naming the method and path (both made printable), with an Allow header.
HttpResponse MethodNotAllowed(const HttpRequest& req, const Target& t, const std::string& allow);

}  // namespace voxcap
