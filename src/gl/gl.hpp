// The GL backend's internals: the OpenGL 4.5 core API (libglvnd's libOpenGL
// exports every entry point, so no loader is needed), a headless EGL
// context, buffers and compute programs. Not a public header.
#pragma once
#ifndef GL_GLEXT_PROTOTYPES
#define GL_GLEXT_PROTOTYPES 1
#endif
#include <GL/glcorearb.h>

#include <cstddef>
#include <string>
#include <vector>

namespace ssvis::gl {

// The shader sources embedded at build time (shaders/, by file name).
const char* shader_file(const char* name);

// A current OpenGL 4.5 core context with no window: EGL's device platform
// (a hardware device before a software one), else Mesa's surfaceless
// platform. Throws Error(Usage) listing each platform tried and why it failed.
class Context {
 public:
  Context();
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;
  void make_current() const;
  const std::string& platform() const { return platform_; }  // e.g. "EGL device 0 (software)"

 private:
  void* display_ = nullptr;  // EGLDisplay
  void* context_ = nullptr;  // EGLContext
  std::string platform_;
};

// A storage buffer that keeps its storage while it is large enough.
class Buffer {
 public:
  Buffer() = default;
  ~Buffer();
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  Buffer(Buffer&& o) noexcept : id_(o.id_), bytes_(o.bytes_) { o.id_ = 0, o.bytes_ = 0; }
  // At least `bytes` (contents undefined after a growth). `what` names the
  // buffer in the error when it exceeds the device's binding limit.
  void ensure(size_t bytes, const char* what);
  void upload(const void* data, size_t bytes, size_t offset = 0);
  void download(void* data, size_t bytes, size_t offset = 0) const;
  void fill_u32(uint32_t value, size_t bytes);  // the first `bytes`
  void bind(GLuint binding) const;
  GLuint id() const { return id_; }
  size_t bytes() const { return bytes_; }

 private:
  GLuint id_ = 0;
  size_t bytes_ = 0;
};

// A compute program from shaders/<name>, with layout.h and common.glsl in
// front and `#include "file"` lines replaced by the embedded file.
class Program {
 public:
  explicit Program(const char* name);
  ~Program();
  Program(const Program&) = delete;
  Program& operator=(const Program&) = delete;
  GLuint id() const { return id_; }
  // Dispatches enough 16x16 groups (or 256-wide groups, dispatch_1d) to
  // cover w x h (or n) invocations, then a storage barrier.
  // With SSVIS_GL_DEBUG=1 in the environment, an OpenGL error before or in
  // a dispatch throws Error(Internal) naming the pass.
  void dispatch_2d(int w, int h) const;
  void dispatch_1d(size_t n) const;
  void dispatch(GLuint groups_x, GLuint groups_y, GLuint groups_z) const;

 private:
  GLuint id_ = 0;
  std::string name_;
};

// Largest storage-buffer binding, bytes (GL_MAX_SHADER_STORAGE_BLOCK_SIZE).
size_t max_binding_bytes();

}  // namespace ssvis::gl
