// make_renderer: the backend a user picks (--backend), built in or not.
#include "ssvis/error.hpp"
#include "ssvis/render.hpp"
#ifdef SSVIS_HAVE_GL
#include "gl/gl.hpp"
#include "ssvis/gl.hpp"
#endif

namespace ssvis {

std::unique_ptr<FrameRenderer> make_renderer(const PointCloud& cloud, Backend backend) {
  if (backend == Backend::Cpu) return std::make_unique<Renderer>(cloud);
#ifdef SSVIS_HAVE_GL
  return std::make_unique<GlRenderer>(cloud);
#else
  fail_device("this ssvis was built without the GL backend (cmake -DSSVIS_GL=ON needs "
              "libegl-dev and libopengl-dev)");
#endif
}

void check_backend(Backend backend) {
  if (backend == Backend::Cpu) return;
#ifdef SSVIS_HAVE_GL
  gl::Context context;  // throws Error(Device) naming what it tried
#else
  make_renderer(PointCloud{}, backend);  // throws: built without GL
#endif
}

}  // namespace ssvis
