// An entry that allocates without end in GetPath on queries whose start column is even (and
// answers the others): under the driver's memory limit that is std::bad_alloc.
#include <cstring>
#include "Entry.h"
#include "octile.h"

void PreprocessMap(const std::vector<bool> &, int, int, const std::string &) {}

void *PrepareForSearch(const std::vector<bool> &bits, int width, int height, const std::string &) {
  return new_map(bits, width, height);
}

bool GetPath(void *data, xyLoc s, xyLoc g, std::vector<xyLoc> &path) {
  if (s.x % 2 == 0) {
    std::vector<char *> hoard;
    for (;;) {
      char *block = new char[1 << 24];
      std::memset(block, 1, 1 << 24);
      hoard.push_back(block);
    }
  }
  std::vector<xyLoc> found = static_cast<OctileMap *>(data)->search(s, g);
  path.insert(path.end(), found.begin(), found.end());
  return true;
}

std::string GetName() { return "test-hog"; }
