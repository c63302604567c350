// Raw HTTP/1.1 over a plain TCP socket, for tests that must send exact
// bytes (invalid UTF-8, encoded slashes, slow or idle connections) or that
// must not depend on an HTTP library's own checks.
//
//   RawReply r = Get(port, "/%2fetc%2fpasswd");
//   EXPECT_EQ(r.status, 404);
#pragma once

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cctype>
#include <cstdlib>
#include <string>

namespace voxcap {

inline int Connect(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

// Reads until the peer closes or `timeout_ms` passes with nothing new.
inline std::string ReadAll(int fd, int timeout_ms) {
  std::string out;
  char buf[65536];
  for (;;) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, timeout_ms) <= 0) break;
    const ssize_t n = read(fd, buf, sizeof buf);
    if (n <= 0) break;
    out.append(buf, static_cast<size_t>(n));
  }
  return out;
}

struct RawReply {
  int status = 0;  // 0 = no HTTP answer (connection dropped)
  std::string head, body;
  bool HasHeader(const std::string& name_lower) const {
    std::string h = head;
    for (char& c : h) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return h.find("\r\n" + name_lower) != std::string::npos;
  }
};

inline RawReply ParseReply(const std::string& raw) {
  RawReply r;
  const size_t end = raw.find("\r\n\r\n");
  if (raw.rfind("HTTP/1.1 ", 0) != 0 || end == std::string::npos) return r;
  r.status = std::atoi(raw.c_str() + 9);
  r.head = raw.substr(0, end + 2);
  r.body = raw.substr(end + 4);
  return r;
}

// Sends `request` (exact bytes) and reads the reply; Connection: close is the caller's.
inline RawReply Raw(int port, const std::string& request) {
  const int fd = Connect(port);
  if (fd < 0) return {};
  static_cast<void>(write(fd, request.data(), request.size()));
  const std::string raw = ReadAll(fd, 5000);
  close(fd);
  return ParseReply(raw);
}

inline RawReply Get(int port, const std::string& target, const std::string& extra_headers = "",
             const std::string& method = "GET") {
  return Raw(port, method + " " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\n" + extra_headers +
                       "Connection: close\r\n\r\n");
}

}  // namespace voxcap
