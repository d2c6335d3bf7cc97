// An entry that returns an invalid path: the optimal waypoints without the start.
#include "Entry.h"
#include "octile.h"

void PreprocessMap(const std::vector<bool> &, int, int, const std::string &) {}

void *PrepareForSearch(const std::vector<bool> &bits, int width, int height, const std::string &) {
  return new_map(bits, width, height);
}

bool GetPath(void *data, xyLoc s, xyLoc g, std::vector<xyLoc> &path) {
  std::vector<xyLoc> found = static_cast<OctileMap *>(data)->search(s, g);
  if (!found.empty()) path.insert(path.end(), found.begin() + 1, found.end());
  return true;
}

std::string GetName() { return "test-invalid"; }
