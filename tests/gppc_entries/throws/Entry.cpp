// An entry whose GetPath throws a C++ exception on queries whose start column is even, and
// answers the others.
#include <stdexcept>
#include "Entry.h"
#include "octile.h"

void PreprocessMap(const std::vector<bool> &, int, int, const std::string &) {}

void *PrepareForSearch(const std::vector<bool> &bits, int width, int height, const std::string &) {
  return new_map(bits, width, height);
}

bool GetPath(void *data, xyLoc s, xyLoc g, std::vector<xyLoc> &path) {
  if (s.x % 2 == 0) throw std::runtime_error("no route table for this start");
  std::vector<xyLoc> found = static_cast<OctileMap *>(data)->search(s, g);
  path.insert(path.end(), found.begin(), found.end());
  return true;
}

std::string GetName() { return "test-throws"; }
