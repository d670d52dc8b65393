// ssvis errors: one exception type, carrying a kind the CLI maps to an exit code.
#pragma once
#include <stdexcept>
#include <string>

namespace ssvis {

// Exit codes of the ssvis CLI, one per kind of failure.
enum class ErrorKind : int {
  Internal = 1,  // a bug: should never happen
  Usage = 2,     // bad command line or option value
  Input = 3,     // unreadable or malformed input file
  Output = 4,    // an output file could not be written
  Device = 5,    // the GL backend cannot run here (no OpenGL 4.5 context, device limits)
};

// Every failure the library reports is an ssvis::Error. The message names the
// file and the place (byte offset or line) where that applies.
class Error : public std::runtime_error {
 public:
  Error(ErrorKind kind, const std::string& message)
      : std::runtime_error(message), kind_(kind) {}
  ErrorKind kind() const { return kind_; }

 private:
  ErrorKind kind_;
};

[[noreturn]] inline void fail_input(const std::string& msg) { throw Error(ErrorKind::Input, msg); }
[[noreturn]] inline void fail_output(const std::string& msg) { throw Error(ErrorKind::Output, msg); }
[[noreturn]] inline void fail_device(const std::string& msg) { throw Error(ErrorKind::Device, msg); }
[[noreturn]] inline void fail_usage(const std::string& msg) { throw Error(ErrorKind::Usage, msg); }

}  // namespace ssvis
