// An entry that does not compile.
#include "Entry.h"

void PreprocessMap(const std::vector<bool> &, int, int, const std::string &) {}

void *PrepareForSearch(const std::vector<bool> &, int, int, const std::string &) {
  int missing = ;
  return nullptr;
}

bool GetPath(void *, xyLoc, xyLoc, std::vector<xyLoc> &) { return true; }

std::string GetName() { return "test-broken"; }
