// The HTTP request path: parsing (Beast, the server's limits), the router,
// query strings, percent-decoding, the token (header, query, cookie), static
// files and JSON bodies, on a live session. Oracles beyond "no crash": every
// answer is one well-formed HTTP response whose headers carry no byte the
// client sent raw (no CR/LF split), a JSON body always parses, and nothing
// outside the web root is ever served.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "tests/fuzz/fuzz_service.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  voxcap::FuzzService& f = voxcap::FuzzService::Get();
  const std::string_view req(reinterpret_cast<const char*>(data), size);
  const std::string res = f.http->Respond(req);
  if (res.empty()) return 0;  // not one complete request
  const size_t end = res.find("\r\n\r\n");
  if (res.rfind("HTTP/1.", 0) != 0 || end == std::string::npos) __builtin_trap();
  const std::string_view head(res.data(), end + 2);
  const std::string_view body(res.data() + end + 4, res.size() - end - 4);
  // Every header line is "Name: value" from the server's own set.
  for (size_t at = head.find("\r\n") + 2; at < head.size();) {
    const size_t eol = head.find("\r\n", at);
    const std::string_view line = head.substr(at, eol - at);
    const size_t colon = line.find(": ");
    if (colon == std::string_view::npos) __builtin_trap();
    static const char* const kOurs[] = {"Server", "Content-Type", "Content-Length", "Connection", "Set-Cookie",
                                        "Cache-Control", "X-Content-Type-Options", "Allow",
                                        "Content-Disposition", "Keep-Alive"};
    bool ours = false;
    for (const char* n : kOurs) ours |= line.substr(0, colon) == n;
    if (!ours) __builtin_trap();
    for (char c : line) {
      if (static_cast<unsigned char>(c) < 0x20 && c != '\t') __builtin_trap();
    }
    at = eol + 2;
  }
  if (head.find("Set-Cookie: ") != std::string_view::npos &&
      head.find("Set-Cookie: voxcap_token=fuzz-token; Path=/; HttpOnly; SameSite=Strict\r\n") ==
          std::string_view::npos) {
    __builtin_trap();
  }
  if (head.find("Content-Type: application/json") != std::string_view::npos && !body.empty() &&
      !nlohmann::json::accept(body)) {
    __builtin_trap();
  }
  // The web root holds one file: any other successful non-API body would be
  // a file from elsewhere.
  if (res.compare(8, 4, " 200") == 0 && head.find("Content-Type: text/html") != std::string_view::npos &&
      !body.empty() && body != "<html></html>") {
    __builtin_trap();
  }
  return 0;
}
