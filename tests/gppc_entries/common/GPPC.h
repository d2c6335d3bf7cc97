// The declarations of the GPPC harness's GPPC.h that an entry relies on (written for the tests).
#ifndef GPPC_GPPC_H
#define GPPC_GPPC_H
#include <stdint.h>
namespace GPPC {
struct xyLoc {
  int16_t x;  // column
  int16_t y;  // row
};
}  // namespace GPPC
#endif
