// The server's structured log, through spdlog: one line per event on stdout,
// "<time> <level> <event> key=value ...", so an operator greps for
// `session_open id=3` and a collector splits on spaces. Values that come
// from clients (session names) are made printable and quoted.
//
//   InitLog("info");
//   LogInfo("session_open", {{"id", "3"}, {"cameras", "8"}});
#pragma once

#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/status.h"

namespace voxcap {

// trace, debug, info, warn, error or off; INVALID_ARGUMENT naming the choices.
Status InitLog(const std::string& level);

using LogFields = std::vector<std::pair<std::string_view, std::string>>;
// `value` quoted (and made printable) when it is not a plain token.
std::string LogLine(std::string_view event, const LogFields& fields);
void LogDebug(std::string_view event, const LogFields& fields = {});
void LogInfo(std::string_view event, const LogFields& fields = {});
void LogWarn(std::string_view event, const LogFields& fields = {});
void LogError(std::string_view event, const LogFields& fields = {});
// A failed call: WARN for the server's own faults (INTERNAL, UNAVAILABLE,
// DATA_LOSS, UNKNOWN), DEBUG for a client's mistake (the client was told).
void LogFailure(std::string_view event, const Status& s, LogFields fields = {});
// Whether LogFailure(s) would write a line at the current level: callers on a
// path a client can flood check it before building the fields.
bool FailureLogged(const Status& s);

}  // namespace voxcap
