// TLS against the real server binary, with certificates made by openssl:
// gRPC, HTTPS and WSS with a server certificate; mutual TLS with a client
// CA (no certificate and a certificate from another CA are both refused);
// plain-text clients get nothing; and the token is never allowed in clear
// text beyond loopback.
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>

#include <boost/asio.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/beast.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "proto/voxcap.grpc.pb.h"
#include "tests/raw_http.h"
#include "tests/server_process.h"
#include "tests/small_rig.h"

namespace voxcap {
namespace {

namespace pb = ::voxcap::v1;
namespace fs = std::filesystem;
namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
namespace ssl = net::ssl;
using tcp = net::ip::tcp;

constexpr char kToken[] = "tls-test-token";

std::string ReadText(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A CA, a server certificate for 127.0.0.1 / localhost signed by it, a
// client certificate signed by it, and a client certificate of another CA.
class Pki {
 public:
  Pki() {
    dir_ = fs::temp_directory_path() / ("voxcap_tls_" + std::to_string(getpid()));
    fs::create_directories(dir_);
    const std::string d = dir_.string();
    std::ofstream(dir_ / "san.cnf") << "subjectAltName=IP:127.0.0.1,DNS:localhost\n";
    const std::string script =
        "set -e; cd " + d + "; "
        "for ca in ca rogue; do openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=$ca "
        "-keyout $ca.key -out $ca.pem; done; "
        "openssl req -newkey rsa:2048 -nodes -subj /CN=127.0.0.1 -keyout server.key -out server.csr; "
        "openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 2 "
        "-extfile san.cnf -out server.pem; "
        "for c in client:ca stranger:rogue; do n=${c%%:*}; a=${c##*:}; "
        "openssl req -newkey rsa:2048 -nodes -subj /CN=$n -keyout $n.key -out $n.csr; "
        "openssl x509 -req -in $n.csr -CA $a.pem -CAkey $a.key -CAcreateserial -days 2 -out $n.pem; done";
    ok_ = std::system(("(" + script + ") >/dev/null 2>&1").c_str()) == 0;
  }
  ~Pki() { fs::remove_all(dir_); }
  bool ok() const { return ok_; }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  std::string text(const std::string& name) const { return ReadText(dir_ / name); }

 private:
  fs::path dir_;
  bool ok_ = false;
};

const Pki& Certs() {
  static Pki* p = new Pki;
  return *p;
}

// gRPC over TLS trusting the test CA, optionally with a client certificate.
std::unique_ptr<pb::Capture::Stub> TlsStub(int port, const std::string& client = "") {
  grpc::SslCredentialsOptions o;
  o.pem_root_certs = Certs().text("ca.pem");
  if (!client.empty()) {
    o.pem_private_key = Certs().text(client + ".key");
    o.pem_cert_chain = Certs().text(client + ".pem");
  }
  return pb::Capture::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::SslCredentials(o)));
}

grpc::Status List(pb::Capture::Stub& stub) {
  grpc::ClientContext c;
  c.AddMetadata("authorization", std::string("Bearer ") + kToken);
  c.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  pb::ListSessionsResponse out;
  return stub.ListSessions(&c, pb::ListSessionsRequest(), &out);
}

// One HTTPS GET; status 0 when the TLS handshake or the request failed.
int HttpsGet(int port, const std::string& target, const std::string& client = "") {
  net::io_context ioc;
  ssl::context ctx(ssl::context::tls_client);
  ctx.load_verify_file(Certs().path("ca.pem"));
  ctx.set_verify_mode(ssl::verify_peer);
  if (!client.empty()) {
    ctx.use_certificate_chain_file(Certs().path(client + ".pem"));
    ctx.use_private_key_file(Certs().path(client + ".key"), ssl::context::pem);
  }
  beast::ssl_stream<beast::tcp_stream> s(ioc, ctx);
  beast::error_code ec;
  beast::get_lowest_layer(s).connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<uint16_t>(port)),
                                     ec);
  if (ec) return 0;
  beast::get_lowest_layer(s).expires_after(std::chrono::seconds(10));
  s.handshake(ssl::stream_base::client, ec);
  if (ec) return 0;
  http::request<http::string_body> req{http::verb::get, target, 11};
  req.set(http::field::host, "127.0.0.1");
  req.set(http::field::authorization, std::string("Bearer ") + kToken);
  http::write(s, req, ec);
  if (ec) return 0;
  beast::flat_buffer buf;
  http::response<http::string_body> res;
  http::read(s, buf, res, ec);
  if (ec) return 0;
  return static_cast<int>(res.result_int());
}

class Tls : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(Certs().ok()) << "openssl could not make the test certificates";
    db_ = fs::temp_directory_path() / ("voxcap_tls_db_" + std::to_string(getpid()) + "_" +
                                       ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(db_);
    fs::create_directories(db_);
  }
  void TearDown() override { fs::remove_all(db_); }
  std::vector<std::string> Args(bool mutual) {
    std::vector<std::string> a = {"--db",       (db_ / "t.db").string(), "--codebook", "",
                                  "--token",    kToken,                  "--tls-cert", Certs().path("server.pem"),
                                  "--tls-key",  Certs().path("server.key")};
    if (mutual) a.insert(a.end(), {"--tls-client-ca", Certs().path("ca.pem")});
    return a;
  }
  fs::path db_;
};

TEST_F(Tls, GrpcHttpsAndWssWithAServerCertificate) {
  ServerProcess server;
  ASSERT_TRUE(server.Start(Args(false)).ok());
  auto stub = TlsStub(server.grpc_port());
  const grpc::Status st = List(*stub);
  EXPECT_TRUE(st.ok()) << st.error_message();
  // A plain-text gRPC client gets no service.
  auto plain = pb::Capture::NewStub(grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
  EXPECT_EQ(List(*plain).error_code(), grpc::StatusCode::UNAVAILABLE);
  // HTTPS answers; plain HTTP on the same port gets no HTTP answer at all.
  EXPECT_EQ(HttpsGet(server.http_port(), "/healthz"), 200);
  EXPECT_EQ(HttpsGet(server.http_port(), "/v1/sessions"), 200);
  EXPECT_EQ(Get(server.http_port(), "/healthz").status, 0);
  // WSS: the live stream of a session over TLS.
  grpc::ClientContext c;
  c.AddMetadata("authorization", std::string("Bearer ") + kToken);
  pb::CreateSessionRequest r;
  r.set_rig(SmallRigYaml());
  pb::Session session;
  ASSERT_TRUE(stub->CreateSession(&c, r, &session).ok());
  net::io_context ioc;
  ssl::context ctx(ssl::context::tls_client);
  ctx.load_verify_file(Certs().path("ca.pem"));
  ctx.set_verify_mode(ssl::verify_peer);
  beast::websocket::stream<beast::ssl_stream<beast::tcp_stream>> ws(ioc, ctx);
  beast::get_lowest_layer(ws).connect(
      tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<uint16_t>(server.http_port())));
  ws.next_layer().handshake(ssl::stream_base::client);
  beast::error_code ec;
  ws.handshake("127.0.0.1", "/v1/sessions/" + std::to_string(session.id()) + "/live?token=" + kToken, ec);
  EXPECT_FALSE(ec) << ec.message();
}

TEST_F(Tls, MutualTlsRefusesClientsWithoutACertificateOfTheCa) {
  ServerProcess server;
  ASSERT_TRUE(server.Start(Args(true)).ok());
  EXPECT_TRUE(List(*TlsStub(server.grpc_port(), "client")).ok());
  EXPECT_FALSE(List(*TlsStub(server.grpc_port())).ok());
  EXPECT_FALSE(List(*TlsStub(server.grpc_port(), "stranger")).ok());
  EXPECT_EQ(HttpsGet(server.http_port(), "/v1/sessions", "client"), 200);
  EXPECT_EQ(HttpsGet(server.http_port(), "/v1/sessions"), 0);
  EXPECT_EQ(HttpsGet(server.http_port(), "/v1/sessions", "stranger"), 0);
}

TEST_F(Tls, TheTokenNeverTravelsInClearBeyondLoopback) {
  int code = 0;
  std::string out = ServerProcess::RunToExit({"--db", (db_ / "t.db").string(), "--codebook", "", "--token", kToken,
                                              "--grpc", "0.0.0.0:0", "--http", ""},
                                             &code);
  EXPECT_NE(code, 0);
  EXPECT_NE(out.find("clear text"), std::string::npos) << out;
  // With TLS the same address is accepted.
  ServerProcess server;
  std::vector<std::string> a = Args(false);
  a.insert(a.end(), {"--grpc", "0.0.0.0:0", "--http", ""});
  EXPECT_TRUE(server.Start(a).ok());
  // Half a TLS configuration is an error, not plain text.
  out = ServerProcess::RunToExit({"--db", (db_ / "u.db").string(), "--tls-cert", Certs().path("server.pem")}, &code);
  EXPECT_NE(code, 0);
  EXPECT_NE(out.find("--tls-key"), std::string::npos) << out;
}

}  // namespace
}  // namespace voxcap
