// Point cloud files: readers by extension, a PLY writer, PNG and PFM images.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "ssvis/cloud.hpp"
#include "ssvis/image.hpp"

namespace ssvis {

// Reads a point cloud, choosing the reader by extension (.ply .pcd .las .xyz
// .txt .pts .csv, any case) and checking the content against it. Formats:
//  - PLY: ascii, binary_little_endian, binary_big_endian; vertex x/y/z of any
//    scalar type; colors red/green/blue (or r/g/b, diffuse_*) as uchar, ushort
//    (scaled by 1/257) or float (0..1); intensity (or scalar_intensity);
//    other properties, list properties and elements are skipped.
//  - PCD: ascii, binary, binary_compressed (LZF); fields x y z, rgb or rgba
//    (packed), intensity; points with a NaN coordinate (organized clouds) are
//    skipped.
//  - LAS 1.0-1.4, uncompressed, point formats 0-10; scale and offset applied;
//    RGB (16 bit, or 8 bit stored in 16 bit fields), intensity.
//  - Text (.xyz .txt .pts .csv): x y z [intensity] [r g b] separated by
//    spaces, tabs, commas or semicolons (where the first data line has a
//    semicolon, commas are decimal marks: "1,5;2,5;3,5"); a UTF-8 byte order
//    mark is skipped; leading non-numeric lines (headers,
//    the PTS point count) are skipped, and so are lines starting with '#';
//    with a header naming the columns (x y z, r g b or red green blue,
//    intensity; any case; after "//" or not, as in "//X Y Z" and "// X Y
//    Z"; an empty comma-separated field names a column too, as the index
//    pandas writes first: ",x,y,z"), the names choose them.
// The offset of the returned cloud is the first point's coordinates rounded
// to whole units, so positions stay small and keep full precision.
// Throws Error(Input) naming the file and the byte offset or line on bad
// input: truncated data, wrong counts, bad headers, NaN/inf coordinates,
// unknown types, an empty cloud.
PointCloud read_cloud(const std::string& path);

// The same, from bytes in memory; `name` chooses the format by its extension
// and names the source in errors.
PointCloud read_cloud_bytes(const std::string& name, const uint8_t* data, size_t size);

// Reads several files (e.g. the tiles of one scan) into one cloud, in order,
// relative to the first file's offset. Colors and intensity are kept only
// when every file has them. Throws like read_cloud().
PointCloud read_clouds(const std::vector<std::string>& paths);

// Writes binary little endian PLY: double x y z (world coordinates, so the
// offset is kept exactly), uchar red green blue if present, float intensity
// if present. Throws Error(Output).
void write_ply(const std::string& path, const PointCloud& cloud);

// 8-bit RGB PNG. Throws Error(Output).
void write_png(const std::string& path, const Image<Rgb8>& image);
// 8-bit gray PNG. Throws Error(Output).
void write_png(const std::string& path, const Image<uint8_t>& image);
// Reads an 8-bit RGB or gray PNG (gray is expanded to RGB). Throws Error(Input).
Image<Rgb8> read_png_rgb(const std::string& path);

// PFM, one float channel ("Pf"), rows stored bottom to top as the format
// defines, scale -1 (little endian). Throws Error(Output).
void write_pfm(const std::string& path, const Image<float>& image);
// Reads a one-channel PFM of either endianness. Throws Error(Input).
Image<float> read_pfm(const std::string& path);

}  // namespace ssvis
