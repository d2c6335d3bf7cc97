// A correct entry that prints debug text to stdout (some of it shaped like the driver's
// replies) and to stderr in every function.
#include <cstdio>
#include <iostream>
#include "Entry.h"
#include "octile.h"

void PreprocessMap(const std::vector<bool> &, int width, int height, const std::string &filename) {
  std::printf("1 OK preprocessing %dx%d into %s\n", width, height, filename.c_str());
}

void *PrepareForSearch(const std::vector<bool> &bits, int width, int height, const std::string &) {
  std::cout << "2 OK 0 0 0 0 0" << std::endl;
  return new_map(bits, width, height);
}

bool GetPath(void *data, xyLoc s, xyLoc g, std::vector<xyLoc> &path) {
  std::printf("3 OK 1 1 1 1 1 0 0\nsearching from %d,%d to %d,%d\n", s.x, s.y, g.x, g.y);
  std::fflush(stdout);
  std::cerr << "debug: GetPath called" << std::endl;
  std::vector<xyLoc> found = static_cast<OctileMap *>(data)->search(s, g);
  path.insert(path.end(), found.begin(), found.end());
  std::cout << "found " << path.size() << " waypoints\n";
  return true;
}

std::string GetName() { return "test-chatty"; }
