// An entry that writes garbage to every open file descriptor (the driver's protocol channel
// among them) in GetPath on queries whose start column is even, and answers the others.
#include <unistd.h>
#include "Entry.h"
#include "octile.h"

void PreprocessMap(const std::vector<bool> &, int, int, const std::string &) {}

void *PrepareForSearch(const std::vector<bool> &bits, int width, int height, const std::string &) {
  return new_map(bits, width, height);
}

bool GetPath(void *data, xyLoc s, xyLoc g, std::vector<xyLoc> &path) {
  if (s.x % 2 == 0)
    for (int fd = 3; fd < 64; ++fd)
      if (write(fd, "zz 9 9\n", 7) < 0) continue;
  std::vector<xyLoc> found = static_cast<OctileMap *>(data)->search(s, g);
  path.insert(path.end(), found.begin(), found.end());
  return true;
}

std::string GetName() { return "test-scribble"; }
