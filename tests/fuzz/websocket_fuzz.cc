// WebSocket frames as the live socket reads them: the server side of a
// Beast WebSocket with the live page's options, after a good handshake,
// fed the fuzzer's bytes as the client's frames (masking, lengths,
// fragments, control frames, close codes). The live socket reads and drops
// every message, as the server does.
#include <cstddef>
#include <cstdint>
#include <string>

#include <boost/beast/_experimental/test/stream.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>

namespace beast = boost::beast;
namespace websocket = beast::websocket;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  boost::asio::io_context ioc;
  beast::test::stream client(ioc), server(ioc);
  client.connect(server);
  websocket::stream<beast::test::stream&> ws(server);
  ws.read_message_max(1 << 20);
  client.write_some(boost::asio::buffer(std::string(
      "GET /v1/sessions/1/live HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: upgrade\r\n"
      "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")));
  beast::error_code ec;
  ws.accept(ec);
  if (ec) __builtin_trap();
  client.write_some(boost::asio::buffer(data, size));
  client.close();
  beast::flat_buffer in;
  for (int i = 0; i < 64 && !ec; ++i) {
    ws.read(in, ec);
    in.consume(in.size());
  }
  return 0;
}
