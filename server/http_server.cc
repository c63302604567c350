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
#include <map>
#include <sstream>
#include <thread>

#include "pipeline/util/text.h"
#include "server/grpc_service.h"
#include "storage/export.h"

namespace voxcap {

extern const char* const kOpenApiJson;  // openapi.cc, generated from proto/openapi.json

namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using Request = http::request<http::string_body>;
using SslStream = beast::ssl_stream<beast::tcp_stream>;
using Response = http::response<http::string_body>;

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

std::string PercentDecode(std::string_view s) {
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
    out += s[i] == '+' ? ' ' : s[i];
  }
  return out;
}

struct Target {
  std::vector<std::string> segments;  // path split at '/', decoded
  std::map<std::string, std::string> query;
  std::string path;
};

Target ParseTarget(std::string_view t) {
  Target out;
  const size_t q = t.find('?');
  out.path = std::string(t.substr(0, q));
  std::string_view path = t.substr(0, q);
  size_t i = 0;
  while (i < path.size()) {
    const size_t j = path.find('/', i);
    const std::string_view seg = path.substr(i, j == std::string_view::npos ? path.npos : j - i);
    if (!seg.empty()) out.segments.push_back(PercentDecode(seg));
    if (j == std::string_view::npos) break;
    i = j + 1;
  }
  if (q != std::string_view::npos) {
    std::string_view qs = t.substr(q + 1);
    while (!qs.empty()) {
      const size_t amp = qs.find('&');
      const std::string_view kv = qs.substr(0, amp);
      const size_t eq = kv.find('=');
      out.query[PercentDecode(kv.substr(0, eq))] =
          eq == std::string_view::npos ? "" : PercentDecode(kv.substr(eq + 1));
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

Response Make(int status, std::string body, const std::string& type, const Request& req) {
  Response res{static_cast<http::status>(status), req.version()};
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

Response Json(const google::protobuf::Message& m, const Request& req) {
  return Make(200, ToJson(m), "application/json", req);
}

Response Error(const Status& s, const Request& req) {
  const std::string body = std::string("{\"error\":{\"code\":") + std::to_string(static_cast<int>(s.code())) +
                           ",\"status\":\"" + StatusCodeName(s.code()) + "\",\"message\":" +
                           // Messages quote client input through Printable; `replace` is the
                           // second line: invalid UTF-8 can never make the encoder throw.
                           nlohmann::json(s.message()).dump(-1, ' ', false,
                                                            nlohmann::json::error_handler_t::replace) +
                           "}}";
  return Make(HttpStatusFor(s.code()), body, "application/json", req);
}

}  // namespace

int HttpStatusFor(StatusCode code) {
  switch (code) {
    case StatusCode::kOk: return 200;
    case StatusCode::kCancelled: return 499;
    case StatusCode::kInvalidArgument: return 400;
    case StatusCode::kOutOfRange: return 400;
    case StatusCode::kDeadlineExceeded: return 504;
    case StatusCode::kNotFound: return 404;
    case StatusCode::kAlreadyExists: return 409;
    case StatusCode::kPermissionDenied: return 403;
    case StatusCode::kUnauthenticated: return 401;
    case StatusCode::kResourceExhausted: return 429;
    case StatusCode::kFailedPrecondition: return 409;
    case StatusCode::kAborted: return 409;
    case StatusCode::kUnimplemented: return 501;
    case StatusCode::kUnavailable: return 503;
    default: return 500;
  }
}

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
  bool Authorized(const Request& req, const Target& t) const;
  Response Handle(const Request& req);
  Response Static(const Request& req, const Target& t);
  Response Api(const Request& req, const Target& t);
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
    Request dummy;
    dummy.version(11);
    dummy.keep_alive(false);
    auto res = std::make_shared<Response>(Error(st, dummy));
    res->result(code);
    res->keep_alive(false);
    Write(res);
  }

  void OnRead(beast::error_code ec);
  void Write(std::shared_ptr<Response> res) {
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

  void Run(Request req, std::string protocol) {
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
    ResultPtr r;
    int64_t skipped = 0;
    if (sub_->Pop(&r, &skipped, std::chrono::milliseconds(0))) {
      pb::FrameResult copy = *r;
      copy.set_skipped_for_subscriber(skipped);
      auto msg = std::make_shared<std::string>(ToJson(copy));
      writing_ = true;
      ws_.async_write(net::buffer(*msg), [self = this->shared_from_this(), msg](beast::error_code ec, size_t) {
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
  Request req = parser_->release();
  server_->sessions->metrics()->http_requests.fetch_add(1, std::memory_order_relaxed);
  if (websocket::is_upgrade(req)) {
    const Target t = ParseTarget(std::string_view(req.target().data(), req.target().size()));
    auto fail = [&](const Status& s) { Write(std::make_shared<Response>(Error(s, req))); };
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
  auto shared_req = std::make_shared<Request>(std::move(req));
  net::post(*server_->workers, [self = this->shared_from_this(), shared_req] {
    auto res = std::make_shared<Response>(self->server_->Handle(*shared_req));
    net::post(self->executor_, [self, res] { self->Write(res); });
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

bool HttpServer::Impl::Authorized(const Request& req, const Target& t) const {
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

Response HttpServer::Impl::Handle(const Request& req) {
  const Target t = ParseTarget(std::string_view(req.target().data(), req.target().size()));
  const bool read_only = req.method() == http::verb::get || req.method() == http::verb::head;
  auto only_get = [&] {
    Response res = Error(Status(StatusCode::kUnimplemented,
                                Printable(std::string(req.method_string())) + " is not allowed on " + Printable(t.path) +
                                    " (GET or HEAD)"),
                         req);
    res.result(http::status::method_not_allowed);
    res.set(http::field::allow, "GET, HEAD");
    return res;
  };
  if (t.path == "/healthz") {
    // Open without a token: orchestrators probe it.
    if (!read_only) return only_get();
    // Not serving while the store cannot write (the reason in the body).
    const std::string problem = stopping ? "stopping" : sessions->store()->Health();
    return problem.empty() ? Make(200, "ok\n", "text/plain", req)
                           : Make(503, Printable(problem, 1000) + "\n", "text/plain; charset=utf-8", req);
  }
  if (!Authorized(req, t)) {
    sessions->metrics()->requests_refused.fetch_add(1, std::memory_order_relaxed);
    return Error(Status(StatusCode::kUnauthenticated,
                        "this server needs an API token: send \"Authorization: Bearer <token>\" "
                        "(or ?token= / the voxcap_token cookie)"),
                 req);
  }
  if (t.path == "/metrics") {
    if (!read_only) return only_get();
    std::string text = RenderPrometheus(*sessions->metrics(), sessions->Gauges());
    if (const MemoryBudget* b = sessions->budget()) {
      text += "# HELP voxcap_memory_budget_bytes The memory budget (--memory-budget).\n"
              "# TYPE voxcap_memory_budget_bytes gauge\nvoxcap_memory_budget_bytes " +
              std::to_string(b->total()) +
              "\n# HELP voxcap_memory_reserved_bytes Reserved from the budget now.\n"
              "# TYPE voxcap_memory_reserved_bytes gauge\nvoxcap_memory_reserved_bytes " +
              std::to_string(b->used()) + "\n";
    }
    return Make(200, text, "text/plain; version=0.0.4", req);
  }
  if (t.path == "/openapi.json") {
    if (!read_only) return only_get();
    return Make(200, kOpenApiJson, "application/json", req);
  }
  if (!t.segments.empty() && t.segments[0] == "v1") return Api(req, t);
  Response res = Static(req, t);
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

Response HttpServer::Impl::Static(const Request& req, const Target& t) {
  if (req.method() != http::verb::get && req.method() != http::verb::head) {
    Response res = Error(Status(StatusCode::kUnimplemented, "only GET for static files"), req);
    res.result(http::status::method_not_allowed);
    res.set(http::field::allow, "GET, HEAD");
    return res;
  }
  if (web_root.empty()) return Error(NotFoundError("no web root is configured"), req);
  StatusOr<std::filesystem::path> p = ResolveStaticPath(web_root, t.segments);
  if (!p.ok()) return Error(NotFoundError(Printable(t.path) + " not found"), req);
  std::ifstream in(*p, std::ios::binary);
  if (!in) return Error(NotFoundError(Printable(t.path) + " not found"), req);
  std::string body((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  static const std::map<std::string, std::string> kTypes = {
      {".html", "text/html; charset=utf-8"}, {".js", "text/javascript"},  {".mjs", "text/javascript"},
      {".css", "text/css"},                  {".json", "application/json"}, {".png", "image/png"},
      {".svg", "image/svg+xml"},             {".ico", "image/x-icon"},    {".map", "application/json"}};
  auto type = kTypes.find(p->extension().string());
  Response res = Make(200, std::move(body), type == kTypes.end() ? "application/octet-stream" : type->second, req);
  res.set(http::field::cache_control, "no-cache");
  res.set("X-Content-Type-Options", "nosniff");
  return res;
}

Response HttpServer::Impl::Api(const Request& req, const Target& t) {
  const auto& s = t.segments;  // s[0] == "v1"
  const bool get = req.method() == http::verb::get, post = req.method() == http::verb::post;
  auto not_allowed = [&] {
    Response res = Error(Status(StatusCode::kUnimplemented,
                                Printable(std::string(req.method_string())) + " is not allowed on " + Printable(t.path)),
                         req);
    res.result(http::status::method_not_allowed);
    return res;
  };
  if (s.size() < 2 || s[1] != "sessions") return Error(NotFoundError("no API at " + Printable(t.path)), req);
  if (s.size() == 2) {
    if (get) {
      StatusOr<std::vector<pb::Session>> all = sessions->List();
      if (!all.ok()) return Error(all.status(), req);
      pb::ListSessionsResponse out;
      for (pb::Session& x : *all) *out.add_sessions() = std::move(x);
      return Json(out, req);
    }
    if (post) {
      pb::CreateSessionRequest r;
      Status st = FromJson(req.body(), &r);
      if (!st.ok()) return Error(st, req);
      StatusOr<pb::Session> created = sessions->Create(r);
      return created.ok() ? Json(*created, req) : Error(created.status(), req);
    }
    return not_allowed();
  }
  StatusOr<int64_t> id = ParseInt("session id", s[2]);
  if (!id.ok()) return Error(id.status(), req);
  if (s.size() == 3) {
    if (!get) return not_allowed();
    StatusOr<pb::Session> x = sessions->Get(*id);
    return x.ok() ? Json(*x, req) : Error(x.status(), req);
  }
  const std::string& what = s[3];
  if (s.size() == 4 && what == "close") {
    if (!post) return not_allowed();
    StatusOr<pb::Session> x = sessions->Close(*id);
    return x.ok() ? Json(*x, req) : Error(x.status(), req);
  }
  if (s.size() == 4 && what == "resume") {
    if (!post) return not_allowed();
    StatusOr<pb::Session> x = sessions->Resume(*id);
    return x.ok() ? Json(*x, req) : Error(x.status(), req);
  }
  if (s.size() == 4 && what == "background") {
    if (!post) return not_allowed();
    pb::BackgroundUpload up;
    Status st = FromJson(req.body(), &up);
    if (!st.ok()) return Error(st, req);
    StatusOr<std::shared_ptr<LiveSession>> live = sessions->Live(*id);
    if (!live.ok()) return Error(live.status(), req);
    std::vector<pb::FrameSet> frames(up.frame_sets().begin(), up.frame_sets().end());
    st = (*live)->SetBackground(frames);
    if (!st.ok()) return Error(st, req);
    pb::BackgroundSummary out;
    out.set_session_id(*id);
    out.set_frames(static_cast<int32_t>(frames.size()));
    return Json(out, req);
  }
  if (s.size() == 4 && what == "frames") {
    if (!post) return not_allowed();
    pb::FrameSet fs;
    Status st = FromJson(req.body(), &fs);
    if (!st.ok()) return Error(st, req);
    StatusOr<std::shared_ptr<LiveSession>> live = sessions->Live(*id);
    if (!live.ok()) return Error(live.status(), req);
    fs.set_session_id(*id);
    auto sink = std::make_shared<ResultQueue>();
    st = (*live)->Submit(std::move(fs), sink);
    if (!st.ok()) return Error(st, req);
    sink->Finish();
    ResultPtr r;
    if (!sink->Pop(&r)) {
      return Error(Status(StatusCode::kAborted, "the frame set was dropped (drop-oldest session)"), req);
    }
    if (r->has_error() && r->error().code() != 0) {
      return Error(Status(static_cast<StatusCode>(r->error().code()),
                          "frame " + std::to_string(r->frame()) + ": " + r->error().message()),
                   req);
    }
    return Json(*r, req);
  }
  if (!get) return not_allowed();
  if (s.size() == 4 && what == "tracks") {
    pb::ListTracksRequest r;
    r.set_session_id(*id);
    auto x = sessions->Tracks(r);
    return x.ok() ? Json(*x, req) : Error(x.status(), req);
  }
  if (s.size() == 6 && what == "tracks" && s[5] == "poses") {
    pb::GetPosesRequest r;
    r.set_session_id(*id);
    StatusOr<int64_t> track = ParseInt("track", s[4]);
    StatusOr<int64_t> from = QueryInt(t, "from_us", 0), to = QueryInt(t, "to_us", 0),
                      size = QueryInt(t, "page_size", 0);
    for (const Status& e : {track.status(), from.status(), to.status(), size.status()}) {
      if (!e.ok()) return Error(e, req);
    }
    r.set_track(static_cast<int32_t>(*track));
    r.set_from_us(*from);
    r.set_to_us(*to);
    r.set_page_size(static_cast<int32_t>(*size));
    if (auto p = t.query.find("page_token"); p != t.query.end()) r.set_page_token(p->second);
    auto x = sessions->Poses(r);
    return x.ok() ? Json(*x, req) : Error(x.status(), req);
  }
  if (s.size() == 4 && what == "presence") {
    pb::GetPresenceRequest r;
    r.set_session_id(*id);
    StatusOr<int64_t> track = QueryInt(t, "track", 0), gap = QueryInt(t, "max_gap_frames", 0);
    if (!track.ok()) return Error(track.status(), req);
    if (!gap.ok()) return Error(gap.status(), req);
    r.set_track(static_cast<int32_t>(*track));
    r.set_max_gap_frames(static_cast<int32_t>(*gap));
    auto x = sessions->Presence(r);
    return x.ok() ? Json(*x, req) : Error(x.status(), req);
  }
  if (s.size() == 4 && what == "events") {
    pb::ListEventsRequest r;
    r.set_session_id(*id);
    StatusOr<int64_t> from = QueryInt(t, "from_us", 0), to = QueryInt(t, "to_us", 0);
    if (!from.ok()) return Error(from.status(), req);
    if (!to.ok()) return Error(to.status(), req);
    r.set_from_us(*from);
    r.set_to_us(*to);
    auto x = sessions->Events(r);
    return x.ok() ? Json(*x, req) : Error(x.status(), req);
  }
  if (s.size() == 4 && what == "export") {
    const auto f = t.query.find("format");
    const std::string name = f == t.query.end() ? "" : f->second;
    static const std::map<std::string, ExportFormat> kFormats = {
        {"csv", ExportFormat::kCsv}, {"jsonl", ExportFormat::kJsonLines},
        {"trc", ExportFormat::kTrc}, {"bvh", ExportFormat::kBvh}};
    auto format = kFormats.find(name);
    if (format == kFormats.end()) {
      return Error(InvalidArgumentError("format: " + Printable(name) + " (expected csv, jsonl, trc or bvh)"), req);
    }
    StatusOr<int64_t> track = QueryInt(t, "track", 0);
    if (!track.ok()) return Error(track.status(), req);
    StatusOr<ExportInfo> info = DescribeExport(*id, static_cast<int>(*track), format->second);
    if (!info.ok()) return Error(info.status(), req);
    std::string body;
    Status st = WriteExport(*sessions->store(), *id, static_cast<int>(*track), format->second,
                            [&](const std::string& chunk) {
                              body += chunk;
                              return body.size() <= options.max_body_bytes * 4;
                            });
    if (!st.ok()) return Error(st, req);
    Response res = Make(200, std::move(body), info->content_type, req);
    res.set(http::field::content_disposition, "attachment; filename=\"" + info->filename + "\"");
    return res;
  }
  return Error(NotFoundError("no API at " + Printable(t.path)), req);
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
  const Request req = parser.release();
  Response res = impl_->Handle(req);
  std::ostringstream out;
  out << res;
  return out.str();
}

HttpServer::HttpServer(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}
HttpServer::~HttpServer() { Shutdown(); }
int HttpServer::port() const { return impl_->port; }

StatusOr<std::unique_ptr<HttpServer>> HttpServer::Start(const HttpOptions& o, SessionManager* sessions) {
  auto impl = std::make_shared<Impl>();
  impl->options = o;
  impl->sessions = sessions;
  impl->workers = std::make_unique<net::thread_pool>(std::max(1, o.workers));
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
