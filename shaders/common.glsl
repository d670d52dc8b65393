// Prepended to every shader after layout.h.
#define SSVIS_INF uintBitsToFloat(0x7f800000u)
#define SSVIS_NAN uintBitsToFloat(0x7fc00000u)
// Mask codes (MaskCode in include/ssvis/stages.hpp).
#define MASK_EMPTY 0u
#define MASK_REMOVED 128u
#define MASK_KEPT 255u
// The 8 sectors: (-1,-1) (0,-1) (1,-1) (1,0) (1,1) (0,1) (-1,1) (-1,0).
const int kDx[8] = int[8](-1, 0, 1, 1, 1, 0, -1, -1);
const int kDy[8] = int[8](-1, -1, -1, 0, 1, 1, 1, 0);
