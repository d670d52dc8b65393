// PNG (libpng) and PFM images.
#include <png.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>

#include "ssvis/error.hpp"
#include "ssvis/io.hpp"

namespace ssvis {
namespace {

struct FileCloser {
  void operator()(FILE* f) const {
    if (f) std::fclose(f);
  }
};

void write_png_raw(const std::string& path, int w, int h, int channels, const uint8_t* px) {
  std::unique_ptr<FILE, FileCloser> f(std::fopen(path.c_str(), "wb"));
  if (!f) fail_output(path + ": cannot create file: " + std::strerror(errno));
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info) {
    png_destroy_write_struct(&png, &info);
    fail_output(path + ": cannot start the PNG encoder");
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    fail_output(path + ": PNG write failed");
  }
  png_init_io(png, f.get());
  png_set_compression_level(png, 3);
  png_set_IHDR(png, info, png_uint_32(w), png_uint_32(h), 8,
               channels == 3 ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int y = 0; y < h; ++y)
    png_write_row(png, const_cast<png_bytep>(px + size_t(y) * size_t(w) * size_t(channels)));
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  if (std::fflush(f.get()) != 0) fail_output(path + ": write failed");
}

}  // namespace

void write_png(const std::string& path, const Image<Rgb8>& im) {
  static_assert(sizeof(Rgb8) == 3);
  write_png_raw(path, im.width, im.height, 3, reinterpret_cast<const uint8_t*>(im.data.data()));
}

void write_png(const std::string& path, const Image<uint8_t>& im) {
  write_png_raw(path, im.width, im.height, 1, im.data.data());
}

Image<Rgb8> read_png_rgb(const std::string& path) {
  png_image img;
  std::memset(&img, 0, sizeof img);
  img.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_file(&img, path.c_str()))
    fail_input(path + ": cannot read PNG: " + img.message);
  img.format = PNG_FORMAT_RGB;
  Image<Rgb8> out(int(img.width), int(img.height));
  if (!png_image_finish_read(&img, nullptr, out.data.data(), 0, nullptr)) {
    png_image_free(&img);
    fail_input(path + ": cannot decode PNG: " + img.message);
  }
  return out;
}

void write_pfm(const std::string& path, const Image<float>& im) {
  std::ofstream f(path, std::ios::binary);
  if (!f) fail_output(path + ": cannot create file");
  f << "Pf\n" << im.width << " " << im.height << "\n-1\n";
  for (int y = im.height - 1; y >= 0; --y)
    f.write(reinterpret_cast<const char*>(&im.at(0, y)), std::streamsize(sizeof(float)) * im.width);
  f.flush();
  if (!f) fail_output(path + ": write failed");
}

Image<float> read_pfm(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) fail_input(path + ": cannot open");
  std::string magic;
  int w = 0, h = 0;
  double scale = 0;
  f >> magic >> w >> h >> scale;
  if (!f || magic != "Pf" || w < 1 || h < 1 || w > 65536 || h > 65536 || scale == 0)
    fail_input(path + ": not a one-channel PFM");
  f.get();  // the single whitespace after the header
  Image<float> im(w, h);
  for (int y = h - 1; y >= 0; --y) {
    f.read(reinterpret_cast<char*>(&im.at(0, y)), std::streamsize(sizeof(float)) * w);
    if (!f) fail_input(path + ": file ends inside the pixel data");
  }
  if (scale > 0)  // big endian
    for (float& v : im.data) {
      uint32_t u;
      std::memcpy(&u, &v, 4);
      u = __builtin_bswap32(u);
      std::memcpy(&v, &u, 4);
    }
  return im;
}

}  // namespace ssvis
