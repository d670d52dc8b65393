// Headless EGL context, buffers and compute programs for the GL backend.
#include <EGL/egl.h>
#include <EGL/eglext.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>

#include "gl/gl.hpp"
#include "../shaders/layout.h"
#include "ssvis/error.hpp"

namespace ssvis::gl {
namespace {

std::string egl_error() {
  std::ostringstream s;
  s << "EGL error 0x" << std::hex << eglGetError();
  return s.str();
}

bool has_extension(const char* list, const char* name) {
  if (!list) return false;
  const size_t n = std::strlen(name);
  for (const char* p = list; (p = std::strstr(p, name)) != nullptr; p += n)
    if ((p == list || p[-1] == ' ') && (p[n] == ' ' || p[n] == '\0')) return true;
  return false;
}

// Initializes `display`, binds OpenGL and makes a 4.5 core context current
// without a surface; on failure returns why (and terminates the display).
std::string try_display(EGLDisplay display, EGLContext& context) {
  if (display == EGL_NO_DISPLAY) return "no display (" + egl_error() + ")";
  EGLint major = 0, minor = 0;
  if (!eglInitialize(display, &major, &minor)) return "eglInitialize failed (" + egl_error() + ")";
  const char* ext = eglQueryString(display, EGL_EXTENSIONS);
  std::string why;
  if (!has_extension(ext, "EGL_KHR_surfaceless_context"))
    why = "no EGL_KHR_surfaceless_context";
  else if (!has_extension(ext, "EGL_KHR_no_config_context") &&
           !has_extension(ext, "EGL_MESA_configless_context"))
    why = "no EGL_KHR_no_config_context";
  else if (!eglBindAPI(EGL_OPENGL_API))
    why = "eglBindAPI(EGL_OPENGL_API) failed (" + egl_error() + ")";
  if (why.empty()) {
    const EGLint attribs[] = {EGL_CONTEXT_MAJOR_VERSION, 4, EGL_CONTEXT_MINOR_VERSION, 5,
                              EGL_CONTEXT_OPENGL_PROFILE_MASK,
                              EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE};
    context = eglCreateContext(display, EGL_NO_CONFIG_KHR, EGL_NO_CONTEXT, attribs);
    if (context == EGL_NO_CONTEXT)
      why = "no OpenGL 4.5 core context (" + egl_error() + ")";
    else if (!eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context)) {
      why = "eglMakeCurrent without a surface failed (" + egl_error() + ")";
      eglDestroyContext(display, context);
      context = EGL_NO_CONTEXT;
    }
  }
  // No eglTerminate: EGL hands every renderer on this device the same
  // display, and terminating it would end the others' contexts too.
  return why;
}

}  // namespace

Context::Context() {
  std::vector<std::string> tried;
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  auto get_display = reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(
      eglGetProcAddress("eglGetPlatformDisplayEXT"));
  EGLContext ctx = EGL_NO_CONTEXT;

  // 1. The device platform: hardware devices first, then software ones.
  if (!has_extension(client, "EGL_EXT_platform_device") || !get_display) {
    tried.push_back("EGL device platform: EGL_EXT_platform_device not supported");
  } else {
    auto query_devices =
        reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
    auto query_string = reinterpret_cast<PFNEGLQUERYDEVICESTRINGEXTPROC>(
        eglGetProcAddress("eglQueryDeviceStringEXT"));
    EGLDeviceEXT devices[16];
    EGLint n = 0;
    if (!query_devices || !query_devices(16, devices, &n) || n == 0) {
      tried.push_back("EGL device platform: no devices (" + egl_error() + ")");
    } else {
      std::vector<std::pair<bool, int>> order;  // (software, index)
      for (int i = 0; i < n; ++i) {
        const char* dext = query_string ? query_string(devices[i], EGL_EXTENSIONS) : nullptr;
        order.push_back({has_extension(dext, "EGL_MESA_device_software"), i});
      }
      std::stable_sort(order.begin(), order.end());
      for (auto [software, i] : order) {
        const std::string name = "EGL device " + std::to_string(i) + (software ? " (software)" : "");
        EGLDisplay d = get_display(EGL_PLATFORM_DEVICE_EXT, devices[i], nullptr);
        const std::string why = try_display(d, ctx);
        if (why.empty()) {
          display_ = d, context_ = ctx, platform_ = name;
          return;
        }
        tried.push_back(name + ": " + why);
      }
    }
  }
  // 2. Mesa's surfaceless platform.
  if (!has_extension(client, "EGL_MESA_platform_surfaceless") || !get_display) {
    tried.push_back("EGL surfaceless platform: EGL_MESA_platform_surfaceless not supported");
  } else {
    EGLDisplay d = get_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
    const std::string why = try_display(d, ctx);
    if (why.empty()) {
      display_ = d, context_ = ctx, platform_ = "EGL surfaceless";
      return;
    }
    tried.push_back("EGL surfaceless platform: " + why);
  }
  std::string msg = "the GL backend found no OpenGL 4.5 context (the CPU backend, --backend cpu, "
                    "needs none); tried:";
  for (const std::string& t : tried) msg += "\n  " + t;
  msg += "\n(on Debian, scripts/setup installs Mesa: libegl-mesa0, libgl1-mesa-dri)";
  fail_device(msg);
}

Context::~Context() {
  if (display_) {
    eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    if (context_) eglDestroyContext(display_, context_);
  }
}

void Context::make_current() const {
  if (!eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context_))
    fail_device("the GL backend could not make its context current (" + egl_error() + ")");
}

// ---- buffers ---------------------------------------------------------------

size_t max_binding_bytes() {
  GLint64 v = 0;
  glGetInteger64v(GL_MAX_SHADER_STORAGE_BLOCK_SIZE, &v);
  return size_t(v);
}

Buffer::~Buffer() {
  if (id_) glDeleteBuffers(1, &id_);
}

void Buffer::ensure(size_t bytes, const char* what) {
  bytes = std::max<size_t>(bytes, 16);
  if (id_ && bytes_ >= bytes) return;
  const size_t limit = max_binding_bytes();
  if (bytes > limit)
    fail_device(std::string("the GL backend's ") + what + " needs " + std::to_string(bytes >> 20) +
               " MiB in one storage buffer; this driver binds at most " +
               std::to_string(limit >> 20) + " MiB (use a smaller image or --backend cpu)");
  if (id_) glDeleteBuffers(1, &id_);
  glCreateBuffers(1, &id_);
  glNamedBufferStorage(id_, GLsizeiptr(bytes), nullptr, GL_DYNAMIC_STORAGE_BIT);
  if (glGetError() == GL_OUT_OF_MEMORY)
    fail_device(std::string("the GL backend is out of memory for its ") + what + " (" +
               std::to_string(bytes >> 20) + " MiB)");
  bytes_ = bytes;
}

void Buffer::upload(const void* data, size_t bytes, size_t offset) {
  glNamedBufferSubData(id_, GLintptr(offset), GLsizeiptr(bytes), data);
}

void Buffer::download(void* data, size_t bytes, size_t offset) const {
  glMemoryBarrier(GL_BUFFER_UPDATE_BARRIER_BIT);
  glGetNamedBufferSubData(id_, GLintptr(offset), GLsizeiptr(bytes), data);
}

void Buffer::fill_u32(uint32_t value, size_t bytes) {
  glClearNamedBufferSubData(id_, GL_R32UI, 0, GLsizeiptr(bytes), GL_RED_INTEGER, GL_UNSIGNED_INT,
                            &value);
}

void Buffer::bind(GLuint binding) const { glBindBufferBase(GL_SHADER_STORAGE_BUFFER, binding, id_); }

// ---- programs --------------------------------------------------------------

namespace {

// `#include "file"` lines replaced by the embedded file (one level deep is
// all the shaders use, but nesting works).
std::string expand(const char* name, int depth = 0) {
  const char* text = shader_file(name);
  if (!text) throw Error(ErrorKind::Internal, std::string("internal error: no embedded shader file ") + name);
  if (depth > 8) throw Error(ErrorKind::Internal, std::string("internal error: shader includes nest too deep at ") + name);
  std::istringstream in(text);
  std::string line, out;
  while (std::getline(in, line)) {
    const size_t a = line.find("#include \"");
    if (a != std::string::npos && line.find_first_not_of(' ') == a) {
      const size_t b = line.find('"', a + 10);
      out += expand(line.substr(a + 10, b - a - 10).c_str(), depth + 1);
    } else {
      out += line;
      out += '\n';
    }
  }
  return out;
}

}  // namespace

Program::Program(const char* name) : name_(name) {
  const std::string src = std::string("#version 450 core\n") + expand("layout.h") +
                          expand("common.glsl") + "#line 1\n" + expand(name);
  const GLuint sh = glCreateShader(GL_COMPUTE_SHADER);
  const char* p = src.c_str();
  glShaderSource(sh, 1, &p, nullptr);
  glCompileShader(sh);
  GLint ok = 0;
  glGetShaderiv(sh, GL_COMPILE_STATUS, &ok);
  auto log_of = [](GLuint obj, bool shader) {
    GLint n = 0;
    shader ? glGetShaderiv(obj, GL_INFO_LOG_LENGTH, &n) : glGetProgramiv(obj, GL_INFO_LOG_LENGTH, &n);
    std::string log(size_t(std::max(n, 1)), '\0');
    shader ? glGetShaderInfoLog(obj, n, nullptr, log.data()) : glGetProgramInfoLog(obj, n, nullptr, log.data());
    return log;
  };
  if (!ok) {
    const std::string log = log_of(sh, true);
    glDeleteShader(sh);
    throw Error(ErrorKind::Internal, "the GL backend could not compile shaders/" + name_ + ":\n" + log);
  }
  id_ = glCreateProgram();
  glAttachShader(id_, sh);
  glLinkProgram(id_);
  glDeleteShader(sh);
  glGetProgramiv(id_, GL_LINK_STATUS, &ok);
  if (!ok) throw Error(ErrorKind::Internal, "the GL backend could not link shaders/" + name_ + ":\n" + log_of(id_, false));
}

Program::~Program() {
  if (id_) glDeleteProgram(id_);
}

bool debug_passes() {
  static const bool on = [] {
    const char* v = std::getenv("SSVIS_GL_DEBUG");
    return v && *v && std::strcmp(v, "0") != 0;
  }();
  return on;
}

void check_errors(const char* when, const std::string& pass) {
  if (!debug_passes()) return;
  if (const GLenum e = glGetError(); e != GL_NO_ERROR) {
    char b[16];
    std::snprintf(b, sizeof b, "0x%04x", unsigned(e));
    throw Error(ErrorKind::Internal, "OpenGL error " + std::string(b) + " " + when + " shaders/" + pass);
  }
}

void Program::dispatch(GLuint gx, GLuint gy, GLuint gz) const {
  check_errors("before", name_);  // from setting this pass's uniforms and buffers
  glUseProgram(id_);
  glDispatchCompute(gx, gy, gz);
  glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT);
  check_errors("in", name_);
}

void Program::dispatch_2d(int w, int h) const {
  dispatch(GLuint((w + SSVIS_LOCAL_2D - 1) / SSVIS_LOCAL_2D),
           GLuint((h + SSVIS_LOCAL_2D - 1) / SSVIS_LOCAL_2D), 1);
}

void Program::dispatch_1d(size_t n) const {
  dispatch(GLuint((n + SSVIS_LOCAL_1D - 1) / SSVIS_LOCAL_1D), 1, 1);
}

}  // namespace ssvis::gl
