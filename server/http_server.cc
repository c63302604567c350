#include "server/http_server.h"

#include <google/protobuf/util/json_util.h>

#include <nlohmann/json.hpp>

#include <atomic>
#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <charconv>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <sstream>
#include <thread>

#include "core/text.h"
#include "server/grpc_service.h"
#include "server/http_api.h"
#include "server/http_message.h"
#include "storage/export.h"

namespace voxcap {

extern const char* const kOpenApiJson;  // openapi.cc, generated from proto/openapi.json

namespace {

namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using SslStream = beast::ssl_stream<beast::tcp_stream>;

}  // namespace

struct HttpServer::Impl : std::enable_shared_from_this<HttpServer::Impl> {
  HttpOptions options;
  SessionManager* sessions = nullptr;
  net::io_context ioc{1};
  tcp::acceptor acceptor{ioc};
  std::unique_ptr<net::thread_pool> workers;
  std::thread io_thread;
  std::atomic<int> connections{0};
  std::atomic<bool> stopping{false};
  int port = 0;
  std::mutex ws_mu;
  // Open WebSockets (closed with a close frame at shutdown) and HTTP
  // connections (their sockets closed), so that every pending handler ends
  // and the I/O thread runs out of work: nothing is left holding this Impl.
  std::vector<std::pair<std::weak_ptr<void>, std::function<void()>>> ws_closers;
  struct ConnEntry {
    std::weak_ptr<void> conn;
    std::function<void()> close;
    // Steady-clock ns since the connection began waiting for a request's
    // headers; 0 while a request is read, handled or answered.
    std::shared_ptr<std::atomic<int64_t>> waiting_since;
  };
  std::vector<ConnEntry> conn_closers;
  // At the connection cap: closes the connection that has waited longest
  // for a request (idle keep-alive or a slow sender). False when every
  // connection is busy with a request.
  bool EvictIdlest();

  std::filesystem::path web_root;  // canonical; empty = no static files
  std::unique_ptr<net::ssl::context> tls;  // set: every connection is TLS
  void Accept();
  bool Authorized(const HttpRequest& req, const Target& t) const;
  // The answer to `req`, given to `done` (at once, or later for a frame upload).
  void Handle(const HttpRequest& req, HttpApi::Done done);
  // Everything but the authorized /v1 API: health, metrics, OpenAPI, static files, 401s.
  HttpResponse Local(const HttpRequest& req, const Target& t);
  HttpResponse Static(const HttpRequest& req, const Target& t);
  std::unique_ptr<HttpApi> api;  // the REST routes under /v1/
};

namespace {

// One HTTP connection: reads requests, hands each to a worker, writes the
// response, and turns into a WebSocket on an upgrade.
// `Stream` is beast::tcp_stream, or SslStream over it when TLS is on.
template <class Stream>
class Connection : public std::enable_shared_from_this<Connection<Stream>> {
 public:
  Connection(Stream stream, std::shared_ptr<HttpServer::Impl> server)
      : stream_(std::move(stream)), executor_(stream_.get_executor()), server_(std::move(server)) {
    ++server_->connections;
  }
  ~Connection() { --server_->connections; }

  void Start() {
    std::weak_ptr<Connection> weak = this->shared_from_this();
    {
      std::lock_guard<std::mutex> l(server_->ws_mu);
      auto& closers = server_->conn_closers;
      std::erase_if(closers, [](const auto& c) { return c.conn.expired(); });
      closers.push_back({weak,
                         [weak] {
                           // On the connection's own strand (its executor, copied at
                           // construction), so never while OnRead hands the stream to
                           // a WebSocket; after that the stream is the socket's.
                           if (auto s = weak.lock()) {
                             net::post(s->executor_, [s] {
                               if (s->upgraded_) return;
                               beast::error_code ignored;
                               beast::get_lowest_layer(s->stream_).socket().close(ignored);
                             });
                           }
                         },
                         waiting_since_});
    }
    if constexpr (std::is_same_v<Stream, SslStream>) {
      // The TLS handshake counts as waiting for a request (idle eviction and
      // the header timeout apply to it).
      waiting_since_->store(std::chrono::steady_clock::now().time_since_epoch().count());
      beast::get_lowest_layer(stream_).expires_after(std::chrono::milliseconds(server_->options.header_timeout_ms));
      stream_.async_handshake(net::ssl::stream_base::server, [self = this->shared_from_this()](beast::error_code ec) {
        if (ec) return;  // not TLS, a bad certificate, or too slow: dropped
        self->Read();
      });
    } else {
      Read();
    }
  }

 private:
  // Headers first, under a short timeout (an idle or dribbling client holds
  // a connection for at most header_timeout_ms), then the body under a
  // longer one.
  void Read() {
    parser_.emplace();
    parser_->body_limit(server_->options.max_body_bytes);
    parser_->header_limit(server_->options.max_header_bytes);
    waiting_since_->store(std::chrono::steady_clock::now().time_since_epoch().count());
    beast::get_lowest_layer(stream_).expires_after(std::chrono::milliseconds(server_->options.header_timeout_ms));
    http::async_read_header(stream_, buffer_, *parser_, [self = this->shared_from_this()](beast::error_code ec, size_t) {
      self->waiting_since_->store(0);
      if (ec) return self->OnRead(ec);
      if (!self->ChargeBody()) return;
      beast::get_lowest_layer(self->stream_)
          .expires_after(std::chrono::milliseconds(self->server_->options.body_timeout_ms));
      http::async_read(self->stream_, self->buffer_, *self->parser_,
                       [self](beast::error_code ec2, size_t) { self->OnRead(ec2); });
    });
  }

  // Reserves the body's memory before it is read; when the budget is
  // spent, answers 429 and closes instead.
  bool ChargeBody() {
    MemoryBudget* budget = server_->options.budget;
    if (!budget) return true;
    const auto length = parser_->content_length();
    const int64_t body = length ? static_cast<int64_t>(*length)
                                : (parser_->chunked() ? static_cast<int64_t>(server_->options.max_body_bytes) : 0);
    if (body == 0) return true;
    StatusOr<MemoryBudget::Lease> l = budget->Reserve(2 * body, "an HTTP request body");
    if (l.ok()) {
      body_lease_ = std::move(*l);
      return true;
    }
    Refuse(l.status(), static_cast<http::status>(HttpStatusFor(l.status().code())));
    return false;
  }

  // Answers an error for a request that was not read whole, and closes.
  void Refuse(const Status& st, http::status code) {
    HttpRequest dummy;
    dummy.version(11);
    dummy.keep_alive(false);
    auto res = std::make_shared<HttpResponse>(ErrorResponse(st, dummy));
    res->result(code);
    res->keep_alive(false);
    Write(res);
  }

  void OnRead(beast::error_code ec);
  void Write(std::shared_ptr<HttpResponse> res) {
    http::async_write(stream_, *res, [self = this->shared_from_this(), res](beast::error_code ec, size_t) {
      self->body_lease_.Release();
      if (ec) return;
      if (res->need_eof() || self->server_->stopping) {
        beast::error_code ignored;
        beast::get_lowest_layer(self->stream_).socket().shutdown(tcp::socket::shutdown_send, ignored);
        return;
      }
      self->Read();
    });
  }

  Stream stream_;
  typename Stream::executor_type executor_;
  bool upgraded_ = false;  // the stream went to a WebSocket (on the strand only)
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<HttpServer::Impl> server_;
  std::shared_ptr<std::atomic<int64_t>> waiting_since_ = std::make_shared<std::atomic<int64_t>>(0);
  MemoryBudget::Lease body_lease_;
};

// A WebSocket that sends every FrameResult of one session as a JSON text
// message. Messages from the browser are read (and ignored) only so that
// pings and the close handshake are answered.
template <class Stream>
class LiveSocket : public std::enable_shared_from_this<LiveSocket<Stream>> {
 public:
  LiveSocket(Stream stream, std::shared_ptr<LiveSession> live, std::shared_ptr<Subscription> sub,
             std::shared_ptr<HttpServer::Impl> server)
      : ws_(std::move(stream)), live_(std::move(live)), sub_(std::move(sub)), server_(std::move(server)) {}

  void Run(HttpRequest req, std::string protocol) {
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.set_option(websocket::stream_base::decorator([protocol](websocket::response_type& res) {
      res.set(http::field::server, "voxcap");
      if (!protocol.empty()) res.set(http::field::sec_websocket_protocol, protocol);
    }));
    ws_.text(true);
    ws_.async_accept(req, [self = this->shared_from_this()](beast::error_code ec) {
      if (ec) return self->Finish();
      std::weak_ptr<LiveSocket> weak = self;
      self->sub_->SetNotify([weak] {
        if (auto s = weak.lock()) net::post(s->ws_.get_executor(), [s] { s->Pump(); });
      });
      self->ReadLoop();
      self->Pump();
    });
  }

  void CloseFromServer() {
    net::post(ws_.get_executor(), [self = this->shared_from_this()] {
      if (self->done_) return;
      self->closing_ = true;
      self->ws_.async_close(websocket::close_code::going_away,
                            [self](beast::error_code) { self->Finish(); });
    });
  }

 private:
  void ReadLoop() {
    ws_.async_read(in_, [self = this->shared_from_this()](beast::error_code ec, size_t) {
      if (ec) return self->Finish();
      self->in_.consume(self->in_.size());
      self->ReadLoop();
    });
  }

  void Pump() {
    if (writing_ || done_ || closing_) return;
    PublishedPtr r;
    int64_t skipped = 0;
    if (sub_->Pop(&r, &skipped, std::chrono::milliseconds(0))) {
      // The JSON every viewer shares, made once; a viewer that lost results
      // gets its own copy saying how many.
      std::shared_ptr<const std::string> own;
      const std::string* msg;
      if (skipped == 0) {
        msg = &r->Json([](const pb::FrameResult& m) { return ToJson(m); });
      } else {
        pb::FrameResult copy = r->result();
        copy.set_skipped_for_subscriber(skipped);
        own = std::make_shared<const std::string>(ToJson(copy));
        msg = own.get();
      }
      writing_ = true;
      // `r` (or `own`) keeps the bytes alive until the write is done.
      ws_.async_write(net::buffer(*msg), [self = this->shared_from_this(), r, own](beast::error_code ec, size_t) {
        self->writing_ = false;
        if (ec) return self->Finish();
        self->Pump();
      });
    } else if (sub_->closed()) {
      closing_ = true;
      ws_.async_close(websocket::close_code::normal, [self = this->shared_from_this()](beast::error_code) {
        self->Finish();
      });
    }
  }

  void Finish() {
    if (done_) return;
    done_ = true;
    live_->Unsubscribe(sub_);
  }

  websocket::stream<Stream> ws_;
  beast::flat_buffer in_;
  std::shared_ptr<LiveSession> live_;
  std::shared_ptr<Subscription> sub_;
  std::shared_ptr<HttpServer::Impl> server_;
  bool writing_ = false, done_ = false, closing_ = false;
};

template <class Stream>
void Connection<Stream>::OnRead(beast::error_code ec) {
  if (ec == http::error::end_of_stream) {
    beast::error_code ignored;
    beast::get_lowest_layer(stream_).socket().shutdown(tcp::socket::shutdown_send, ignored);
    return;
  }
  if (ec == http::error::body_limit) {
    return Refuse(Status(StatusCode::kResourceExhausted, "request body larger than " +
                                                             std::to_string(server_->options.max_body_bytes) +
                                                             " bytes (the server's limit)"),
                  http::status::payload_too_large);
  }
  if (ec == http::error::header_limit) {
    return Refuse(Status(StatusCode::kResourceExhausted, "request headers larger than " +
                                                             std::to_string(server_->options.max_header_bytes) +
                                                             " bytes (the server's limit)"),
                  http::status::request_header_fields_too_large);
  }
  if (ec) return;
  HttpRequest req = parser_->release();
  server_->sessions->metrics()->http_requests.fetch_add(1, std::memory_order_relaxed);
  if (websocket::is_upgrade(req)) {
    const Target t = ParseTarget(std::string_view(req.target().data(), req.target().size()));
    auto fail = [&](const Status& s) { Write(std::make_shared<HttpResponse>(ErrorResponse(s, req))); };
    if (!(t.segments.size() == 4 && t.segments[0] == "v1" && t.segments[1] == "sessions" &&
          t.segments[3] == "live")) {
      return fail(NotFoundError("no WebSocket at " + Printable(t.path) + " (use /v1/sessions/{id}/live)"));
    }
    if (!server_->Authorized(req, t)) {
      server_->sessions->metrics()->requests_refused.fetch_add(1, std::memory_order_relaxed);
      return fail(Status(StatusCode::kUnauthenticated,
                         "this server needs an API token: ?token=, the voxcap_token cookie, or the "
                         "subprotocol \"token.<token>\""));
    }
    StatusOr<int64_t> id = ParseInt("session", t.segments[2]);
    if (!id.ok()) return fail(id.status());
    StatusOr<std::shared_ptr<LiveSession>> live = server_->sessions->Live(*id);
    if (!live.ok()) return fail(live.status());
    StatusOr<std::shared_ptr<Subscription>> sub = (*live)->Subscribe();
    if (!sub.ok()) return fail(sub.status());
    // Answer with the "voxcap" subprotocol when the client offers it.
    std::string protocol;
    const std::string offered(req[http::field::sec_websocket_protocol]);
    if (offered.find("voxcap") != std::string::npos) protocol = "voxcap";
    beast::get_lowest_layer(stream_).expires_never();
    upgraded_ = true;
    auto ws = std::make_shared<LiveSocket<Stream>>(std::move(stream_), *live, *sub, server_);
    {
      std::lock_guard<std::mutex> l(server_->ws_mu);
      auto& closers = server_->ws_closers;
      std::erase_if(closers, [](const auto& c) { return c.first.expired(); });
      std::weak_ptr<LiveSocket<Stream>> weak = ws;
      closers.emplace_back(weak, [weak] {
        if (auto s = weak.lock()) s->CloseFromServer();
      });
    }
    ws->Run(std::move(req), protocol);
    return;
  }
  // Handlers may wait (a frame's result, a close), so they run on a worker.
  auto shared_req = std::make_shared<HttpRequest>(std::move(req));
  net::post(*server_->workers, [self = this->shared_from_this(), shared_req] {
    self->server_->Handle(*shared_req, [self, shared_req](HttpResponse res) {
      auto r = std::make_shared<HttpResponse>(std::move(res));
      net::post(self->executor_, [self, r] { self->Write(r); });
    });
  });
}

}  // namespace

void HttpServer::Impl::Accept() {
  acceptor.async_accept(net::make_strand(ioc), [self = shared_from_this()](beast::error_code ec,
                                                                          tcp::socket socket) {
    if (ec || self->stopping) return;
    if (self->connections >= self->options.max_connections && !self->EvictIdlest()) {
      beast::error_code ignored;
      socket.close(ignored);  // every connection is busy with a request: refused at once
      self->sessions->metrics()->requests_refused.fetch_add(1, std::memory_order_relaxed);
    } else if (self->tls) {
      std::make_shared<Connection<SslStream>>(SslStream(std::move(socket), *self->tls), self)->Start();
    } else {
      std::make_shared<Connection<beast::tcp_stream>>(beast::tcp_stream(std::move(socket)), self)->Start();
    }
    self->Accept();
  });
}

bool HttpServer::Impl::EvictIdlest() {
  std::lock_guard<std::mutex> l(ws_mu);
  std::erase_if(conn_closers, [](const ConnEntry& c) { return c.conn.expired(); });
  ConnEntry* idlest = nullptr;
  int64_t oldest = INT64_MAX;
  for (ConnEntry& c : conn_closers) {
    const int64_t since = c.waiting_since->load();
    if (since != 0 && since < oldest) {
      oldest = since;
      idlest = &c;
    }
  }
  if (!idlest) return false;
  idlest->waiting_since->store(0);  // not chosen twice while its close is pending
  idlest->close();
  return true;
}

bool HttpServer::Impl::Authorized(const HttpRequest& req, const Target& t) const {
  const std::string& token = options.token;
  if (token.empty()) return true;
  const std::string auth(req[http::field::authorization]);
  if (auth.rfind("Bearer ", 0) == 0 && TokenMatches(auth.substr(7), token)) return true;
  if (auto q = t.query.find("token"); q != t.query.end() && TokenMatches(q->second, token)) return true;
  const std::string cookie(req[http::field::cookie]);
  for (size_t k = cookie.find("voxcap_token="); k != std::string::npos;
       k = cookie.find("voxcap_token=", k + 1)) {
    if (k > 0 && cookie[k - 1] != ' ' && cookie[k - 1] != ';') continue;
    const size_t start = k + 13, end = cookie.find(';', start);
    if (TokenMatches(cookie.substr(start, end == std::string::npos ? end : end - start), token)) return true;
  }
  const std::string protocols(req[http::field::sec_websocket_protocol]);
  for (size_t k = protocols.find("token."); k != std::string::npos; k = protocols.find("token.", k + 1)) {
    const size_t start = k + 6, end = protocols.find_first_of(", ", start);
    if (TokenMatches(protocols.substr(start, end == std::string::npos ? end : end - start), token)) return true;
  }
  return false;
}

void HttpServer::Impl::Handle(const HttpRequest& req, HttpApi::Done done) {
  const Target t = ParseTarget(std::string_view(req.target().data(), req.target().size()));
  const bool api_path = !t.segments.empty() && t.segments[0] == "v1" && t.path != "/healthz";
  if (api_path && Authorized(req, t)) return api->Handle(req, t, std::move(done));
  done(Local(req, t));
}

HttpResponse HttpServer::Impl::Local(const HttpRequest& req, const Target& t) {
  const bool read_only = req.method() == http::verb::get || req.method() == http::verb::head;

  if (t.path == "/healthz") {
    // Open without a token: orchestrators probe it.
    if (!read_only) return MethodNotAllowed(req, t, "GET, HEAD");
    // Not serving while the store cannot write (the reason in the body).
    const std::string problem = stopping ? "stopping" : sessions->store()->Health();
    return problem.empty() ? MakeResponse(200, "ok\n", "text/plain", req)
                           : MakeResponse(503, Printable(problem, 1000) + "\n", "text/plain; charset=utf-8", req);
  }
  if (!Authorized(req, t)) {
    sessions->metrics()->requests_refused.fetch_add(1, std::memory_order_relaxed);
    return ErrorResponse(Status(StatusCode::kUnauthenticated,
                        "this server needs an API token: send \"Authorization: Bearer <token>\" "
                        "(or ?token= / the voxcap_token cookie)"),
                 req);
  }
  if (t.path == "/metrics") {
    if (!read_only) return MethodNotAllowed(req, t, "GET, HEAD");
    std::string text = RenderPrometheus(*sessions->metrics(), sessions->Gauges());
    if (const MemoryBudget* b = sessions->budget()) {
      text += "# HELP voxcap_memory_budget_bytes The memory budget (--memory-budget).\n"
              "# TYPE voxcap_memory_budget_bytes gauge\nvoxcap_memory_budget_bytes " +
              std::to_string(b->total()) +
              "\n# HELP voxcap_memory_reserved_bytes Reserved from the budget now.\n"
              "# TYPE voxcap_memory_reserved_bytes gauge\nvoxcap_memory_reserved_bytes " +
              std::to_string(b->used()) + "\n";
    }
    return MakeResponse(200, text, "text/plain; version=0.0.4", req);
  }
  if (t.path == "/openapi.json") {
    if (!read_only) return MethodNotAllowed(req, t, "GET, HEAD");
    return MakeResponse(200, kOpenApiJson, "application/json", req);
  }
  HttpResponse res = Static(req, t);
  // A page opened with ?token= keeps it in a cookie, so the page's own
  // requests (scripts, the WebSocket) carry it too. Only the server's own
  // token is ever written (never the query's bytes), and only when the query
  // carried exactly that token; Start() refused tokens that are not
  // cookie-safe.
  if (!options.token.empty()) {
    if (auto q = t.query.find("token"); q != t.query.end() && TokenMatches(q->second, options.token)) {
      res.set(http::field::set_cookie, "voxcap_token=" + options.token + "; Path=/; HttpOnly; SameSite=Strict");
    }
  }
  return res;
}

StatusOr<std::filesystem::path> ResolveStaticPath(const std::filesystem::path& root,
                                                  const std::vector<std::string>& segments) {
  if (root.empty()) return NotFoundError("no web root");
  namespace fs = std::filesystem;
  // Segments are percent-decoded: one that decodes to a separator, a dot
  // segment, a NUL or a hidden name never reaches the file system.
  for (const std::string& s : segments) {
    if (s.empty() || s == "." || s == ".." || s.front() == '.' ||
        s.find_first_of(std::string("/\\\0", 3)) != std::string::npos) {
      return NotFoundError("not found");
    }
  }
  fs::path p = root;
  for (const std::string& s : segments) p /= s;
  std::error_code ec;
  if (fs::is_directory(p, ec)) p /= "index.html";
  // Canonical (symlinks resolved) and still under the canonical root.
  const fs::path real = fs::canonical(p, ec);
  if (ec) return NotFoundError("not found");
  auto r = root.begin(), q = real.begin();
  for (; r != root.end(); ++r, ++q) {
    if (q == real.end() || *r != *q) return NotFoundError("not found");
  }
  if (!fs::is_regular_file(real, ec)) return NotFoundError("not found");
  return real;
}

HttpResponse HttpServer::Impl::Static(const HttpRequest& req, const Target& t) {
  if (req.method() != http::verb::get && req.method() != http::verb::head) {
    return MethodNotAllowed(req, t, "GET, HEAD");
  }
  if (web_root.empty()) return ErrorResponse(NotFoundError("no web root is configured"), req);
  StatusOr<std::filesystem::path> p = ResolveStaticPath(web_root, t.segments);
  if (!p.ok()) return ErrorResponse(NotFoundError(Printable(t.path) + " not found"), req);
  std::ifstream in(*p, std::ios::binary);
  if (!in) return ErrorResponse(NotFoundError(Printable(t.path) + " not found"), req);
  std::string body((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  static const std::map<std::string, std::string> kTypes = {
      {".html", "text/html; charset=utf-8"}, {".js", "text/javascript"},  {".mjs", "text/javascript"},
      {".css", "text/css"},                  {".json", "application/json"}, {".png", "image/png"},
      {".svg", "image/svg+xml"},             {".ico", "image/x-icon"},    {".map", "application/json"}};
  auto type = kTypes.find(p->extension().string());
  HttpResponse res = MakeResponse(200, std::move(body), type == kTypes.end() ? "application/octet-stream" : type->second, req);
  res.set(http::field::cache_control, "no-cache");
  res.set("X-Content-Type-Options", "nosniff");
  return res;
}

std::string HttpServer::Respond(std::string_view request) {
  http::request_parser<http::string_body> parser;
  parser.body_limit(impl_->options.max_body_bytes);
  parser.header_limit(impl_->options.max_header_bytes);
  parser.eager(true);
  beast::error_code ec;
  parser.put(net::buffer(request.data(), request.size()), ec);
  if (!ec && !parser.is_done()) parser.put_eof(ec);
  if (ec || !parser.is_done()) return "";
  const HttpRequest req = parser.release();
  std::promise<HttpResponse> answer;
  std::future<HttpResponse> got = answer.get_future();
  impl_->Handle(req, [&answer](HttpResponse r) { answer.set_value(std::move(r)); });
  HttpResponse res = got.get();
  std::ostringstream out;
  out << res;
  return out.str();
}

HttpServer::HttpServer(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}
HttpServer::~HttpServer() { Shutdown(); }
int HttpServer::port() const { return impl_->port; }

Status HttpOptions::Check() const {
  if (address.empty()) return InvalidArgumentError("http: no address");
  if (max_body_bytes < 1024) return InvalidArgumentError("http: max_body_bytes is " + std::to_string(max_body_bytes) + " (at least 1024)");
  if (max_header_bytes < 1024) {
    return InvalidArgumentError("http: max_header_bytes is " + std::to_string(max_header_bytes) + " (at least 1024)");
  }
  if (max_connections < 1) {
    return InvalidArgumentError("--http-connections is " + std::to_string(max_connections) + " (at least 1)");
  }
  if (header_timeout_ms < 1) {
    return InvalidArgumentError("--http-header-timeout-ms is " + std::to_string(header_timeout_ms) + " (at least 1)");
  }
  if (body_timeout_ms < 1) return InvalidArgumentError("http: body_timeout_ms is " + std::to_string(body_timeout_ms) + " (at least 1)");
  if (workers < 1 || workers > 1024) return InvalidArgumentError("http: workers is " + std::to_string(workers) + " (1 to 1024)");
  if (tls_cert_file.empty() != tls_key_file.empty()) return InvalidArgumentError("http: TLS needs both a certificate and a key");
  if (!tls_client_ca_file.empty() && tls_cert_file.empty()) return InvalidArgumentError("http: a client CA needs TLS");
  return OkStatus();
}

StatusOr<std::unique_ptr<HttpServer>> HttpServer::Start(const HttpOptions& o, SessionManager* sessions) {
  VOXCAP_RETURN_IF_ERROR(o.Check());
  auto impl = std::make_shared<Impl>();
  impl->options = o;
  impl->sessions = sessions;
  impl->workers = std::make_unique<net::thread_pool>(std::max(1, o.workers));
  net::thread_pool* pool = impl->workers.get();
  impl->api = std::make_unique<HttpApi>(sessions, o.max_body_bytes,
                                        [pool](std::function<void()> f) { net::post(*pool, std::move(f)); });
  if (!o.web_root.empty()) {
    std::error_code ec;
    impl->web_root = std::filesystem::canonical(o.web_root, ec);
    if (ec || !std::filesystem::is_directory(impl->web_root)) {
      return InvalidArgumentError("http: web root " + Printable(o.web_root) + " is not a directory");
    }
  }
  if (!o.tls_cert_file.empty() || !o.tls_key_file.empty()) {
    // TLS 1.2 and 1.3 only.
    auto ctx = std::make_unique<net::ssl::context>(net::ssl::context::tls_server);
    ctx->set_options(net::ssl::context::default_workarounds | net::ssl::context::no_sslv2 |
                     net::ssl::context::no_sslv3 | net::ssl::context::no_tlsv1 | net::ssl::context::no_tlsv1_1 |
                     net::ssl::context::single_dh_use);
    beast::error_code ec;
    ctx->use_certificate_chain_file(o.tls_cert_file, ec);
    if (ec) return InvalidArgumentError("http: TLS certificate " + Printable(o.tls_cert_file) + ": " + ec.message());
    ctx->use_private_key_file(o.tls_key_file, net::ssl::context::pem, ec);
    if (ec) return InvalidArgumentError("http: TLS key " + Printable(o.tls_key_file) + ": " + ec.message());
    if (!o.tls_client_ca_file.empty()) {
      ctx->load_verify_file(o.tls_client_ca_file, ec);
      if (ec) return InvalidArgumentError("http: TLS client CA " + Printable(o.tls_client_ca_file) + ": " + ec.message());
      ctx->set_verify_mode(net::ssl::verify_peer | net::ssl::verify_fail_if_no_peer_cert);
    }
    impl->tls = std::move(ctx);
  }
  const size_t colon = o.address.rfind(':');
  if (colon == std::string::npos) return InvalidArgumentError("http: address \"" + o.address + "\" is not host:port");
  std::string host = o.address.substr(0, colon);
  if (host.size() > 2 && host.front() == '[') host = host.substr(1, host.size() - 2);
  if (host == "localhost") host = "127.0.0.1";
  StatusOr<int64_t> port = ParseInt("http port", o.address.substr(colon + 1));
  if (!port.ok()) return port.status();
  beast::error_code ec;
  const net::ip::address addr = net::ip::make_address(host, ec);
  if (ec) return InvalidArgumentError("http: \"" + host + "\" is not an IP address");
  const tcp::endpoint ep(addr, static_cast<uint16_t>(*port));
  impl->acceptor.open(ep.protocol(), ec);
  if (!ec) impl->acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) impl->acceptor.bind(ep, ec);
  if (!ec) impl->acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) return UnavailableError("http: cannot listen on " + o.address + ": " + ec.message());
  impl->port = impl->acceptor.local_endpoint().port();
  impl->Accept();
  Impl* raw = impl.get();
  impl->io_thread = std::thread([raw] { raw->ioc.run(); });
  return std::unique_ptr<HttpServer>(new HttpServer(std::move(impl)));
}

void HttpServer::Shutdown() {
  if (!impl_ || impl_->stopping.exchange(true)) return;
  net::post(impl_->ioc, [impl = impl_] {
    beast::error_code ignored;
    impl->acceptor.close(ignored);
  });
  {
    std::lock_guard<std::mutex> l(impl_->ws_mu);
    for (auto& [weak, close] : impl_->ws_closers) close();
    impl_->ws_closers.clear();
  }
  impl_->workers->join();  // requests being handled get their answers first
  {
    std::lock_guard<std::mutex> l(impl_->ws_mu);
    for (auto& c : impl_->conn_closers) c.close();
    impl_->conn_closers.clear();
  }
  // With the acceptor and every socket closed, the I/O thread runs out of
  // work and returns; a peer that never answers a WebSocket close is cut
  // off after 2 s.
  std::thread watchdog;
  std::mutex m;
  std::condition_variable cv;
  bool done = false;
  watchdog = std::thread([&] {
    std::unique_lock<std::mutex> l(m);
    if (!cv.wait_for(l, std::chrono::seconds(2), [&] { return done; })) impl_->ioc.stop();
  });
  if (impl_->io_thread.joinable()) impl_->io_thread.join();
  {
    std::lock_guard<std::mutex> l(m);
    done = true;
  }
  cv.notify_all();
  watchdog.join();
  // Handlers left behind by a forced stop hold the Impl: destroy them now.
  impl_->ioc.restart();
  impl_->ioc.poll();
}

}  // namespace voxcap
