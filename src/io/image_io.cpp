// PNG (written with zlib, read with libpng) and PFM images.
#include <png.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <new>
#include <sstream>
#include <string>
#include <vector>

#include "ssvis/error.hpp"
#include "ssvis/io.hpp"

namespace ssvis {
namespace {

struct FileCloser {
  void operator()(FILE* f) const {
    if (f) std::fclose(f);
  }
};

// PNG is written with zlib directly (and read back with libpng). Each row is
// filtered with whichever of none, sub and up leaves the smaller sum of its
// bytes' magnitudes, taken as signed (libpng's heuristic, over three of its
// five filters), and the rows are compressed at deflate level 2 in strips of
// about 256 KiB of filtered bytes, the strips in parallel. Each strip is a
// raw deflate stream of its own ended by a sync flush (the last by the
// stream's end), so that the strips concatenate into one zlib stream, as
// pigz does; each is an IDAT chunk. The strips follow from the image's size
// alone, so the file's bytes are the same for any thread count. The room's
// 1024x1024 color image (1.5 MB) took 22-27 ms on 2 cores against 98-131 ms
// through libpng at level 3 with all five filters tried, for 1.3% more
// bytes (docs/performance.md, twentieth round).
constexpr int kPngLevel = 2;
constexpr size_t kPngStripBytes = size_t(1) << 18;

void put32(uint8_t* out, uint32_t v) {
  out[0] = uint8_t(v >> 24), out[1] = uint8_t(v >> 16), out[2] = uint8_t(v >> 8), out[3] = uint8_t(v);
}

uint32_t magnitudes(const uint8_t* f, size_t n) {
  uint32_t s = 0;
  for (size_t i = 0; i < n; ++i) s += uint32_t(std::abs(int(int8_t(f[i]))));
  return s;
}

// Row `r` (n bytes, bpp a pixel; `up` the row above, or null for the first)
// filtered into out[0..n] (out[0]: the filter's type). sub and up: scratch.
void filter_row(const uint8_t* r, const uint8_t* up, size_t n, size_t bpp, uint8_t* sub, uint8_t* upf,
                uint8_t* out) {
  for (size_t i = 0; i < n; ++i) sub[i] = uint8_t(r[i] - (i >= bpp ? r[i - bpp] : 0));
  uint32_t best = magnitudes(r, n), s = magnitudes(sub, n);
  const uint8_t* pick = r;
  out[0] = 0;
  if (s < best) best = s, pick = sub, out[0] = 1;
  if (up) {
    for (size_t i = 0; i < n; ++i) upf[i] = uint8_t(r[i] - up[i]);
    if (magnitudes(upf, n) < best) pick = upf, out[0] = 2;
  }
  std::memcpy(out + 1, pick, n);
}

void write_png_raw(const std::string& path, int w, int h, int channels, const uint8_t* px) {
  if (w < 1 || h < 1)
    fail_output(path + ": cannot write a PNG of " + std::to_string(w) + "x" + std::to_string(h) + " pixels");
  const size_t row = size_t(w) * size_t(channels), bpp = size_t(channels);
  const int rows = int(std::clamp<size_t>(kPngStripBytes / (row + 1), 1, size_t(h)));
  const int strips = (h + rows - 1) / rows;
  const size_t n_strips = size_t(strips);
  std::vector<std::vector<uint8_t>> idat(n_strips);
  std::vector<uLong> adler(n_strips), length(n_strips);
  int failed = Z_OK;  // a zlib error in some strip (Z_MEM_ERROR: no memory)
#pragma omp parallel
  {
    z_stream z{};
    const bool ready = deflateInit2(&z, kPngLevel, Z_DEFLATED, -15, 8, Z_DEFAULT_STRATEGY) == Z_OK;
    std::vector<uint8_t> filtered, sub, upf;
#pragma omp for schedule(dynamic)
    for (int s = 0; s < strips; ++s) {
      int rc = ready ? Z_OK : Z_MEM_ERROR;
      try {  // (no exception may leave the parallel region)
        const int y0 = s * rows, y1 = std::min(h, y0 + rows);
        if (rc == Z_OK) {
          sub.resize(row), upf.resize(row);
          filtered.resize((row + 1) * size_t(y1 - y0));
          for (int y = y0; y < y1; ++y)
            filter_row(px + size_t(y) * row, y ? px + size_t(y - 1) * row : nullptr, row, bpp, sub.data(), upf.data(),
                       filtered.data() + size_t(y - y0) * (row + 1));
          adler[size_t(s)] = adler32(1L, filtered.data(), uInt(filtered.size()));
          length[size_t(s)] = uLong(filtered.size());
          rc = deflateReset(&z);
        }
        if (rc == Z_OK) {
          // Room for the zlib header before the first strip and the
          // Adler-32 after the last, so that each strip is written as it is.
          const bool last = s == strips - 1;
          const size_t lead = s == 0 ? 2 : 0, tail = last ? 4 : 0;
          std::vector<uint8_t>& out = idat[size_t(s)];
          out.resize(lead + deflateBound(&z, uLong(filtered.size())) + 16 + tail);  // + the sync flush's empty block
          z.next_in = filtered.data();
          z.avail_in = uInt(filtered.size());
          z.next_out = out.data() + lead;
          z.avail_out = uInt(out.size() - lead - tail);
          rc = deflate(&z, last ? Z_FINISH : Z_SYNC_FLUSH);
          // Done when all input is in and, for a flush, room was left over
          // (with none left zlib may hold part of the flush back).
          if (rc == (last ? Z_STREAM_END : Z_OK) && z.avail_in == 0 && (last || z.avail_out > 0)) {
            rc = Z_OK;
            out.resize(out.size() - z.avail_out);  // (the tail's room stays at the end)
          } else if (rc == Z_OK || rc == Z_STREAM_END) {
            rc = Z_BUF_ERROR;  // (the bound leaves room: not reached)
          }
        }
      } catch (const std::bad_alloc&) {
        rc = Z_MEM_ERROR;
      }
      if (rc != Z_OK) {
#pragma omp atomic write
        failed = rc;
      }
    }
    if (ready) deflateEnd(&z);
  }
  if (failed != Z_OK) fail_output(path + ": PNG compression failed (zlib error " + std::to_string(failed) + ")");

  // The zlib stream: a header (deflate, 32 KiB window, no dictionary), the
  // strips, the Adler-32 of all filtered bytes.
  uLong sum = adler[0];
  for (size_t s = 1; s < adler.size(); ++s) sum = adler32_combine(sum, adler[s], z_off_t(length[s]));
  uint8_t ihdr[13] = {};
  put32(ihdr, uint32_t(w)), put32(ihdr + 4, uint32_t(h));
  ihdr[8] = 8;                      // bits a sample
  ihdr[9] = channels == 3 ? 2 : 0;  // RGB or gray; compression, filter, interlace 0
  static_assert(0x7801 % 31 == 0);  // the header's check bits
  idat.front()[0] = 0x78, idat.front()[1] = 0x01;
  put32(idat.back().data() + idat.back().size() - 4, uint32_t(sum));

  std::unique_ptr<FILE, FileCloser> f(std::fopen(path.c_str(), "wb"));
  if (!f) fail_output(path + ": cannot create file: " + std::strerror(errno));
  int err = 0;  // the first failure's errno
  auto put = [&](const void* bytes, size_t n) {
    if (!err && n && std::fwrite(bytes, 1, n, f.get()) != n) err = errno ? errno : EIO;
  };
  // A chunk: length, type, data, the CRC of type and data.
  auto chunk = [&](const char* type, const uint8_t* data, size_t n) {
    uint8_t head[8], crc[4];
    put32(head, uint32_t(n));
    std::memcpy(head + 4, type, 4);
    const uLong of_type = crc32(0L, head + 4, 4);  // (crc32 of a null buffer would restart at 0)
    put32(crc, uint32_t(n ? crc32(of_type, data, uInt(n)) : of_type));
    put(head, 8), put(data, n), put(crc, 4);
  };
  static const uint8_t kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  put(kSignature, 8);
  chunk("IHDR", ihdr, sizeof ihdr);
  for (const std::vector<uint8_t>& strip : idat) chunk("IDAT", strip.data(), strip.size());
  chunk("IEND", nullptr, 0);
  if (!err && std::fflush(f.get()) != 0) err = errno ? errno : EIO;
  if (std::fclose(f.release()) != 0 && !err) err = errno ? errno : EIO;
  if (err) {
    // No half-written file left behind (but never a device such as /dev/full).
    std::error_code ec;
    if (std::filesystem::is_regular_file(path, ec)) std::filesystem::remove(path, ec);
    fail_output(path + ": write failed: " + std::strerror(err));
  }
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
