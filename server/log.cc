#include "server/log.h"

#include <cctype>

#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

#include "core/text.h"

namespace voxcap {

namespace {

// One logger for the process, made once; spdlog's loggers are thread-safe.
spdlog::logger& Logger() {
  static spdlog::logger* log = [] {
    auto l = spdlog::stdout_logger_mt("voxcap");
    l->set_pattern("%Y-%m-%dT%H:%M:%S.%eZ %l %v", spdlog::pattern_time_type::utc);
    l->flush_on(spdlog::level::trace);  // a line is out before the next event (tests read it)
    return l.get();
  }();
  return *log;
}

bool PlainToken(std::string_view v) {
  if (v.empty()) return false;
  for (unsigned char c : v) {
    if (!(std::isalnum(c) || c == '.' || c == ':' || c == '/' || c == '-' || c == '_' || c == '[' ||
          c == ']' || c == ',')) {
      return false;
    }
  }
  return true;
}

void Log(spdlog::level::level_enum level, std::string_view event, const LogFields& fields) {
  spdlog::logger& l = Logger();
  if (!l.should_log(level)) return;
  l.log(level, "{}", LogLine(event, fields));
}

}  // namespace

Status InitLog(const std::string& level) {
  static const std::pair<const char*, spdlog::level::level_enum> kLevels[] = {
      {"trace", spdlog::level::trace}, {"debug", spdlog::level::debug},
      {"info", spdlog::level::info},   {"warn", spdlog::level::warn},
      {"error", spdlog::level::err},   {"off", spdlog::level::off}};
  for (const auto& [name, value] : kLevels) {
    if (level == name) {
      Logger().set_level(value);
      return OkStatus();
    }
  }
  return InvalidArgumentError("log level " + Printable(level) +
                              " (expected trace, debug, info, warn, error or off)");
}

std::string LogLine(std::string_view event, const LogFields& fields) {
  std::string line(event);
  for (const auto& [key, value] : fields) {
    line += ' ';
    line += key;
    line += '=';
    if (PlainToken(value)) {
      line += value;
    } else {
      line += Printable(value, 300);  // quoted, control bytes and invalid UTF-8 escaped
    }
  }
  return line;
}

void LogDebug(std::string_view event, const LogFields& fields) {
  Log(spdlog::level::debug, event, fields);
}
void LogInfo(std::string_view event, const LogFields& fields) {
  Log(spdlog::level::info, event, fields);
}
void LogWarn(std::string_view event, const LogFields& fields) {
  Log(spdlog::level::warn, event, fields);
}
void LogError(std::string_view event, const LogFields& fields) {
  Log(spdlog::level::err, event, fields);
}

namespace {
spdlog::level::level_enum FailureLevel(const Status& s) {
  const StatusCode c = s.code();
  const bool ours = c == StatusCode::kInternal || c == StatusCode::kUnavailable ||
                    c == StatusCode::kDataLoss || c == StatusCode::kUnknown;
  return ours ? spdlog::level::warn : spdlog::level::debug;
}
}  // namespace

bool FailureLogged(const Status& s) { return Logger().should_log(FailureLevel(s)); }

void LogFailure(std::string_view event, const Status& s, LogFields fields) {
  if (!FailureLogged(s)) return;
  fields.emplace_back("code", StatusCodeName(s.code()));
  fields.emplace_back("message", s.message());
  Log(FailureLevel(s), event, fields);
}

}  // namespace voxcap
