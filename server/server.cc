#include "server/server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/resource_quota.h>

#include <arpa/inet.h>
#include <netinet/in.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <sstream>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "core/text.h"
#include "server/grpc_service.h"
#include "server/http_server.h"

namespace voxcap {

bool IsLoopbackAddress(const std::string& host_port) {
  std::string host = host_port;
  if (!host.empty() && host[0] == '[') {
    const size_t close = host.find(']');
    if (close == std::string::npos) return false;
    host = host.substr(1, close - 1);  // [::1]:port
  } else if (const size_t colon = host.rfind(':'); colon != std::string::npos &&
                                                    host.find(':') == colon) {
    host = host.substr(0, colon);  // name:port or a.b.c.d:port
  }
  if (host == "localhost") return true;
  // Only a literal address counts: "127.evil.example" is a name, not 127/8.
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  if (inet_pton(AF_INET6, host.c_str(), &v6) == 1) return IN6_IS_ADDR_LOOPBACK(&v6);
  return false;
}

namespace {

// A PEM file's text; INVALID_ARGUMENT naming the flag when it cannot be read
// or holds no PEM block.
StatusOr<std::string> ReadPem(const std::string& path, const std::string& flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return InvalidArgumentError(flag + ": cannot read " + path);
  std::stringstream ss;
  ss << in.rdbuf();
  if (ss.str().find("-----BEGIN ") == std::string::npos) {
    return InvalidArgumentError(flag + ": " + path + " is not a PEM file");
  }
  return ss.str();
}

}  // namespace

struct VoxcapServer::Impl {
  ServerOptions options;
  Metrics metrics;
  std::unique_ptr<MemoryBudget> budget;
  MemoryBudget::Lease baseline;  // the process at start and gRPC's buffers
  std::unique_ptr<SqliteStore> store;
  std::shared_ptr<const Codebook> codebook;
  std::unique_ptr<SessionManager> sessions;
  std::unique_ptr<CaptureService> service;
  std::unique_ptr<grpc::Server> grpc;
  std::unique_ptr<HttpServer> http;
  int grpc_port = 0, http_port = 0;
  bool stopped = false;
  // Mirrors the store's health into gRPC health (grpc.health.v1) every
  // 250 ms: NOT_SERVING while the store cannot write.
  std::thread health;
  std::mutex health_mu;
  std::condition_variable health_cv;
  bool health_stop = false;

  void WatchHealth() {
    std::unique_lock<std::mutex> l(health_mu);
    bool serving = true;
    while (!health_cv.wait_for(l, std::chrono::milliseconds(250), [&] { return health_stop; })) {
      const bool ok = store->Health().empty();
      if (ok != serving) {
        grpc->GetHealthCheckService()->SetServingStatus(ok);
        serving = ok;
      }
    }
  }
};

VoxcapServer::VoxcapServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
VoxcapServer::~VoxcapServer() { Shutdown(); }

Status ServerOptions::Check() const {
  auto at_least = [](const char* flag, int64_t v, int64_t lo) {
    return v >= lo ? OkStatus()
                   : InvalidArgumentError(std::string(flag) + " is " + std::to_string(v) + " (at least " +
                                          std::to_string(lo) + ")");
  };
  if (grpc_address.empty() || grpc_address.rfind(':') == std::string::npos) {
    return InvalidArgumentError("--grpc \"" + Printable(grpc_address) + "\" is not host:port");
  }
  if (!http_address.empty() && http_address.rfind(':') == std::string::npos) {
    return InvalidArgumentError("--http \"" + Printable(http_address) + "\" is not host:port");
  }
  if (db_path.empty()) return InvalidArgumentError("--db: no database file");
  VOXCAP_RETURN_IF_ERROR(at_least("--max-message-bytes", max_message_bytes, 1024));
  VOXCAP_RETURN_IF_ERROR(at_least("grpc_shutdown_grace_ms", grpc_shutdown_grace_ms, 0));
  VOXCAP_RETURN_IF_ERROR(at_least("--grpc-window-bytes", grpc_stream_window_bytes, 0));
  VOXCAP_RETURN_IF_ERROR(at_least("grpc_max_streams_per_connection", grpc_max_streams_per_connection, 1));
  VOXCAP_RETURN_IF_ERROR(at_least("--http-connections", http_max_connections, 1));
  VOXCAP_RETURN_IF_ERROR(at_least("--http-header-timeout-ms", http_header_timeout_ms, 1));
  VOXCAP_RETURN_IF_ERROR(at_least("--memory-budget", memory_budget, 0));
  VOXCAP_RETURN_IF_ERROR(limits.Check());
  VOXCAP_RETURN_IF_ERROR(streams.Check());
  VOXCAP_RETURN_IF_ERROR(storage.Check());
  if (!token.empty()) {
    // The token travels in a header, a URL and a cookie: only characters
    // that are safe in all three (the cookie is then never built from
    // anything a client sent).
    static const std::string kSafe =
        "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-._~+/=";
    if (token.size() > 512 || token.find_first_not_of(kSafe) != std::string::npos) {
      return InvalidArgumentError("token: use up to 512 characters of A-Z a-z 0-9 - . _ ~ + / =");
    }
  }
  const bool tls = !tls_cert.empty() || !tls_key.empty();
  if (tls && (tls_cert.empty() || tls_key.empty())) {
    return InvalidArgumentError("TLS needs both --tls-cert and --tls-key");
  }
  if (!tls_client_ca.empty() && !tls) return InvalidArgumentError("--tls-client-ca needs --tls-cert and --tls-key");
  if (!allow_insecure_remote) {
    for (const std::string& a : {grpc_address, http_address}) {
      if (a.empty() || IsLoopbackAddress(a)) continue;
      if (token.empty()) {
        return FailedPreconditionError(
            "refusing to listen on " + a + " without an API token: set --token (or VOXCAP_TOKEN), "
            "or pass --allow-insecure-remote");
      }
      if (!tls) {
        return FailedPreconditionError("refusing to send the API token in clear text on " + a +
                                       ": give --tls-cert and --tls-key, or pass --allow-insecure-remote");
      }
    }
  }
  return OkStatus();
}

StatusOr<std::unique_ptr<VoxcapServer>> VoxcapServer::Start(const ServerOptions& o) {
  VOXCAP_RETURN_IF_ERROR(o.Check());
  const bool tls = !o.tls_cert.empty() || !o.tls_key.empty();
  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::InsecureServerCredentials();
  if (tls) {
    grpc::SslServerCredentialsOptions so(o.tls_client_ca.empty()
                                             ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                                             : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
    grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
    VOXCAP_ASSIGN_OR_RETURN(pair.private_key, ReadPem(o.tls_key, "--tls-key"));
    VOXCAP_ASSIGN_OR_RETURN(pair.cert_chain, ReadPem(o.tls_cert, "--tls-cert"));
    so.pem_key_cert_pairs.push_back(pair);
    if (!o.tls_client_ca.empty()) {
      VOXCAP_ASSIGN_OR_RETURN(so.pem_root_certs, ReadPem(o.tls_client_ca, "--tls-client-ca"));
    }
    credentials = grpc::SslServerCredentials(so);
  }
  auto impl = std::make_unique<Impl>();
  impl->options = o;
  VOXCAP_ASSIGN_OR_RETURN(impl->store, SqliteStore::Open(o.db_path, o.storage));
  if (!o.codebook_path.empty()) {
    StatusOr<std::unique_ptr<Codebook>> cb = Codebook::Load(o.codebook_path);
    if (!cb.ok()) return cb.status().WithPrefix("codebook");
    impl->codebook = std::shared_ptr<const Codebook>(std::move(*cb));
  }
  // The budget: what the process holds now (the codebook, the libraries)
  // and gRPC's transport buffers are charged first; the rest is for
  // sessions, frame sets, uploads and HTTP bodies.
  impl->budget = std::make_unique<MemoryBudget>(o.memory_budget > 0 ? o.memory_budget : DefaultMemoryBudget());
  const int64_t grpc_bytes = std::min<int64_t>(impl->budget->total() / 4, int64_t{2} << 30);
  {
    StatusOr<MemoryBudget::Lease> base = impl->budget->Reserve(ResidentBytes() + grpc_bytes, "the server itself");
    if (!base.ok()) {
      return Status(StatusCode::kFailedPrecondition, "--memory-budget " + FormatBytes(impl->budget->total()) +
                                                         " is too small: " + base.status().message());
    }
    impl->baseline = std::move(*base);
  }
  impl->sessions = std::make_unique<SessionManager>(impl->store.get(), impl->codebook, o.limits,
                                                    &impl->metrics, impl->budget.get());
  impl->service = std::make_unique<CaptureService>(impl->sessions.get(), o.token, o.streams);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder b;
  b.AddListeningPort(o.grpc_address, credentials, &impl->grpc_port);
  b.RegisterService(impl->service.get());
  b.SetMaxReceiveMessageSize(o.max_message_bytes);
  b.SetMaxSendMessageSize(o.max_message_bytes);
  // Transport memory is capped, streams per connection too, and dead peers
  // are found by keepalive pings. (No call holds a thread: see
  // grpc_service.h.)
  grpc::ResourceQuota quota("voxcap");
  quota.Resize(static_cast<size_t>(grpc_bytes));
  b.SetResourceQuota(quota);
  b.AddChannelArgument(GRPC_ARG_MAX_CONCURRENT_STREAMS, o.grpc_max_streams_per_connection);
  b.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, 60000);
  b.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 20000);
  b.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_IDLE_MS, 300000);
  if (o.grpc_stream_window_bytes > 0) {
    // A fixed, small per-stream receive window (no BDP probing): a client
    // that outruns its session is held back by a frame set or two in the
    // transport instead of dozens, so backpressure keeps latency bounded.
    b.AddChannelArgument(GRPC_ARG_HTTP2_BDP_PROBE, 0);
    b.AddChannelArgument(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, o.grpc_stream_window_bytes);
  }
  impl->grpc = b.BuildAndStart();
  if (!impl->grpc || impl->grpc_port == 0) {
    return UnavailableError("cannot listen for gRPC on " + o.grpc_address + " (address in use?)");
  }
  impl->grpc->GetHealthCheckService()->SetServingStatus(true);
  if (!o.http_address.empty()) {
    HttpOptions ho;
    ho.address = o.http_address;
    ho.web_root = o.web_root;
    ho.token = o.token;
    ho.max_body_bytes = static_cast<size_t>(o.max_message_bytes);
    ho.max_connections = o.http_max_connections;
    ho.header_timeout_ms = o.http_header_timeout_ms;
    ho.budget = impl->budget.get();
    ho.tls_cert_file = o.tls_cert;
    ho.tls_key_file = o.tls_key;
    ho.tls_client_ca_file = o.tls_client_ca;
    StatusOr<std::unique_ptr<HttpServer>> http = HttpServer::Start(ho, impl->sessions.get());
    if (!http.ok()) {
      impl->grpc->Shutdown();
      return http.status();
    }
    impl->http = std::move(*http);
    impl->http_port = impl->http->port();
  }
  Impl* raw = impl.get();
  impl->health = std::thread([raw] { raw->WatchHealth(); });
  return std::unique_ptr<VoxcapServer>(new VoxcapServer(std::move(impl)));
}

int VoxcapServer::grpc_port() const { return impl_->grpc_port; }
int VoxcapServer::http_port() const { return impl_->http_port; }
SessionManager& VoxcapServer::sessions() { return *impl_->sessions; }
const MemoryBudget& VoxcapServer::budget() const { return *impl_->budget; }

void VoxcapServer::Shutdown() {
  if (!impl_ || impl_->stopped) return;
  impl_->stopped = true;
  {
    std::lock_guard<std::mutex> l(impl_->health_mu);
    impl_->health_stop = true;
  }
  impl_->health_cv.notify_all();
  if (impl_->health.joinable()) impl_->health.join();
  // 1. Stop accepting: new calls are refused; open streams get the grace
  //    period to finish, then are cancelled.
  impl_->grpc->GetHealthCheckService()->SetServingStatus(false);
  if (impl_->http) impl_->http->Shutdown();
  impl_->grpc->Shutdown(std::chrono::system_clock::now() +
                        std::chrono::milliseconds(impl_->options.grpc_shutdown_grace_ms));
  // 2. Drain every session and 3. commit what is queued.
  impl_->sessions->Shutdown();
  static_cast<void>(impl_->store->Flush());
}

}  // namespace voxcap
