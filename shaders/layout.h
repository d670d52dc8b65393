// The GL backend's one source of truth for binding points, uniform
// locations, work-group sizes and counters: included by the C++ side
// (src/gl/) and prepended to every shader in this folder (plain #defines
// that both the C preprocessor and GLSL read).
//
// Conventions, as on the CPU (include/ssvis/stages.hpp): images are row
// major, pixel (x, y) at y * W + x, y down; depths are view-space z in scene
// units; an empty pixel's index is SSVIS_NO_POINT.
#ifndef SSVIS_SHADERS_LAYOUT_H
#define SSVIS_SHADERS_LAYOUT_H

#define SSVIS_LOCAL_1D 256  // threads per group, 1D passes (points, cells)
#define SSVIS_LOCAL_2D 16   // 16 x 16 threads per group, image passes
#define SSVIS_NO_POINT 0xffffffffu
#define SSVIS_BATCH 4096    // points per culling batch of the GL backend (its PointBatches::size)
#define SSVIS_MAX_LEVELS 16 // pyramid levels a shader can address

// Storage-buffer binding points, one per role (drivers give 80 or more;
// a pass declares at most 16, GL_MAX_COMPUTE_SHADER_STORAGE_BLOCKS).
#define B_POSITIONS 0    // float[3 n] of one chunk of points, relative to the offset
#define B_VISIBLE 1      // uint per batch: 1 when the batch may be in view
#define B_DEPTH_BITS 2   // uint per pixel: min float bits of the points' depths
#define B_INDEX 3        // uint per pixel: winning point, SSVIS_NO_POINT where none
#define B_COUNTERS 4     // uint[C_COUNT]
#define B_POINT_DEPTH 5  // float per pixel: depth of the winner, 0 where none
#define B_Z0 6           // float per pixel: pyramid level 0, +inf where none
#define B_ZUP 7          // float: pyramid levels 1.., one after another
#define B_SRCUP 8        // uint: level-0 pixel (y << 16 | x) of levels 1..
#define B_LEVEL 9        // uint per pixel: neighbourhood level
#define B_MASK 10        // uint per pixel: MaskCode
#define B_CELLS 11       // Cell per density cell
#define B_ATTRIB 12      // uint (packed color) or float (intensity) per point of a chunk
#define B_FILL_W_IN 13   // fill: weights of the level read
#define B_FILL_V_IN 14   // fill: vec4 (r, g, b, z) of the level read
#define B_FILL_W_OUT 15  // fill: weights of the level written
#define B_FILL_V_OUT 16  // fill: vec4 of the level written
#define B_OCC_IN 17      // uint per cell: occupancy of the level read
#define B_OCC_OUT 18     // uint per cell: occupancy of the level written
#define B_CLOSED 19      // uint per pixel: closed background sectors (bits)
#define B_FILLED 20      // vec4 per pixel: filled r, g, b, depth
#define B_WEIGHT 21      // float per pixel: final fill weight
#define B_LOG_DEPTH 22  // float per pixel: log2 of the filled depth, NaN where unfilled
#define B_COLOR 23      // uint per pixel: final RGBA8 (r in the low byte)

// Counters (B_COUNTERS), cleared each frame.
#define C_CULLED 0
#define C_PIXELS 1
#define C_REMOVED 2
#define C_KEPT 3
#define C_COUNT 4

// Uniform locations. Passes declare only those they use.
#define U_SIZE 0          // ivec2: the image (or the level written), W x H
#define U_COUNT 1         // uint: points in this chunk
#define U_FIRST 2         // uint: index of the chunk's first point in the cloud
#define U_R 72             // float[9]: camera rotation, row major (ViewTransform::R)
#define U_T 4             // vec3: camera translation
#define U_INTRINSICS 5    // vec4: fx, fy, cx, cy
#define U_NEAR 6          // float
#define U_IN_SIZE 7       // ivec2: the level read
#define U_IN_OFFSET 8     // uint: its first texel in its buffer
#define U_OUT_OFFSET 9    // uint: the first texel of the level written
#define U_LEVEL 10        // int: pyramid level (of the pass, or the one read)
#define U_PARAM 11        // float: fixed level; front threshold e; ...
#define U_CELL 12         // int: density cell side, pixels
#define U_GRID 13         // ivec2: density grid size
#define U_FLAGS 14        // int: pass flags (F_*)
#define U_CAMERA 15       // vec4: cx - 0.5, cy - 0.5, 1 / fx, 1 / fy (rebuilding positions)
#define U_THRESHOLD 16    // float: threshold x 8 (occlusion); e scale (density)
#define U_TOP 17          // int: top level (occlusion: pyramid; fill: background)
#define U_BACKGROUND 18   // vec3: background color 0..1
#define U_EDL 19          // vec2: strength, radius
#define U_SECTORS 20      // int: background_sectors
#define U_INTENSITY 21    // vec2: intensity min, 1 / (max - min) (0 when max <= min)
#define U_BOUNDS 24       // float[12]: level bounds (depth_level_bounds / density_level_bounds)
#define U_LEVEL_SIZE 40   // ivec2[SSVIS_MAX_LEVELS]: pyramid level sizes
#define U_LEVEL_OFFSET 56 // uint[SSVIS_MAX_LEVELS]: their first texels in B_ZUP / B_SRCUP

// Pass flags (U_FLAGS).
#define F_RELATIVE_E 1    // density: e = U_THRESHOLD x zmin, else U_PARAM
#define F_MEDIAN 2        // density: 3x3 median over the cell levels
#define F_EDL 4           // shade: eye-dome lighting
#define F_FIRST 8         // background: the first level (write, not OR); fill_push: level 0
#define F_COLOR 16        // albedo: packed colors, else intensity; neither: gray
#define F_CARRIED 32      // project_index: the winners' colors (with F_COLOR) or intensities'
                          // bits (B_ATTRIB), not their indices; albedo: B_INDEX holds those;
                          // floor_stream: read B_ATTRIB too

#endif
