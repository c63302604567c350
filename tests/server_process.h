// Runs the real voxcap-server binary as a child process for tests and
// benchmarks: started on port 0, its chosen port read from its first line.
//
//   ServerProcess server;
//   ASSERT_TRUE(server.Start({"--db", path}).ok());
//   VoxcapClient::Connect({.server = server.address()});
//   server.Kill(SIGKILL);
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "core/status.h"

namespace voxcap {

class ServerProcess {
 public:
  ServerProcess() = default;
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;
  ~ServerProcess() { Kill(SIGKILL); }

  // The binary next to the tests (VOXCAP_SERVER_BINARY is set by CMake).
  static std::string Binary() { return VOXCAP_SERVER_BINARY; }

  // Starts the server with `args` plus "--grpc 127.0.0.1:0" and "--http
  // 127.0.0.1:0" unless given; waits for the lines naming the ports.
  Status Start(std::vector<std::string> args, int timeout_ms = 60000) {
    bool has_grpc = false, has_http = false;
    for (const std::string& a : args) {
      has_grpc |= a == "--grpc";
      has_http |= a == "--http";
    }
    if (!has_grpc) args.insert(args.end(), {"--grpc", "127.0.0.1:0"});
    if (!has_http) args.insert(args.end(), {"--http", "127.0.0.1:0"});
    int out[2];
    if (pipe(out) != 0) return InternalError("pipe failed");
    pid_ = fork();
    if (pid_ < 0) return InternalError("fork failed");
    if (pid_ == 0) {
      dup2(out[1], STDOUT_FILENO);
      close(out[0]);
      close(out[1]);
      std::vector<char*> argv;
      std::string bin = Binary();
      argv.push_back(bin.data());
      for (std::string& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(bin.c_str(), argv.data());
      _exit(127);
    }
    close(out[1]);
    fd_ = out[0];
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    std::string line;
    while (std::chrono::steady_clock::now() < deadline) {
      char c;
      const ssize_t n = read(fd_, &c, 1);
      if (n <= 0) {
        int status = 0;
        waitpid(pid_, &status, 0);
        pid_ = -1;
        return UnavailableError("voxcap-server exited before listening (status " +
                                std::to_string(WEXITSTATUS(status)) + "): " + log_);
      }
      log_ += c;
      if (c != '\n') {
        line += c;
        continue;
      }
      ParsePort(line, "gRPC on ", &grpc_port_);
      ParsePort(line, "HTTP on ", &http_port_);
      if (line.find("database") != std::string::npos) {
        // Keep draining its output so the server never blocks on a full pipe.
        drain_ = std::thread([fd = fd_] {
          char buf[4096];
          while (read(fd, buf, sizeof buf) > 0) {
          }
        });
        return grpc_port_ > 0 ? OkStatus() : UnavailableError("no gRPC port in: " + log_);
      }
      line.clear();
    }
    return Status(StatusCode::kDeadlineExceeded, "voxcap-server did not start in time: " + log_);
  }

  std::string address() const { return "127.0.0.1:" + std::to_string(grpc_port_); }
  int grpc_port() const { return grpc_port_; }
  int http_port() const { return http_port_; }
  pid_t pid() const { return pid_; }
  bool running() const { return pid_ > 0; }

  // Sends `sig` and waits for the process; returns its exit status (-1 if not running).
  int Kill(int sig) {
    if (pid_ <= 0) return -1;
    kill(pid_, sig);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    if (drain_.joinable()) drain_.join();
    if (fd_ >= 0) close(fd_);
    fd_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }

  // Runs the server with `args` expecting it to refuse to start; returns its output.
  static std::string RunToExit(std::vector<std::string> args, int* exit_code) {
    std::string cmd = Binary();
    for (const std::string& a : args) cmd += " '" + a + "'";
    cmd += " 2>&1";
    std::string out;
    FILE* p = popen(cmd.c_str(), "r");
    char buf[512];
    while (p && fgets(buf, sizeof buf, p)) out += buf;
    const int st = p ? pclose(p) : -1;
    *exit_code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
    return out;
  }

 private:
  static void ParsePort(const std::string& line, const std::string& key, int* port) {
    const size_t k = line.find(key);
    if (k == std::string::npos) return;
    const size_t colon = line.rfind(':');
    if (colon != std::string::npos) *port = std::atoi(line.c_str() + colon + 1);
  }

  pid_t pid_ = -1;
  int fd_ = -1;
  int grpc_port_ = 0, http_port_ = 0;
  std::string log_;
  std::thread drain_;
};

}  // namespace voxcap
