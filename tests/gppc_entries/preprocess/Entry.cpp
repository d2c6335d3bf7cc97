// An entry that preprocesses to disk: PreprocessMap writes the map's connected components to
// `filename` (and logs the call to $GPPC_TEST_LOG); PrepareForSearch reads them back (aborting
// if the file is missing) and GetPath answers "no path" at once between components.
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include "Entry.h"
#include "octile.h"

namespace {
struct State {
  OctileMap *map;
  std::vector<int> component;
};

std::vector<int> components(const OctileMap &m) {
  std::vector<int> label(m.width * m.height, -1);
  int next = 0;
  for (int v = 0; v < m.width * m.height; ++v) {
    if (!m.free[v] || label[v] >= 0) continue;
    std::vector<int> stack(1, v);
    label[v] = next;
    while (!stack.empty()) {
      int u = stack.back();
      stack.pop_back();
      int x = u % m.width, y = u / m.width;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          if ((!dx && !dy) || !m.open(x + dx, y + dy)) continue;
          if (dx && dy && (!m.open(x + dx, y) || !m.open(x, y + dy))) continue;
          int w = (y + dy) * m.width + (x + dx);
          if (label[w] < 0) {
            label[w] = next;
            stack.push_back(w);
          }
        }
    }
    ++next;
  }
  return label;
}
}  // namespace

void PreprocessMap(const std::vector<bool> &bits, int width, int height, const std::string &filename) {
  OctileMap *m = new_map(bits, width, height);
  std::vector<int> label = components(*m);
  std::ofstream out(filename.c_str(), std::ios::binary);
  out.write(reinterpret_cast<const char *>(label.data()), label.size() * sizeof(int));
  if (const char *log = std::getenv("GPPC_TEST_LOG")) {
    FILE *f = std::fopen(log, "a");
    std::fprintf(f, "preprocess %s\n", filename.c_str());
    std::fclose(f);
  }
  delete m;
}

void *PrepareForSearch(const std::vector<bool> &bits, int width, int height, const std::string &filename) {
  State *state = new State;
  state->map = new_map(bits, width, height);
  state->component.resize(width * height);
  std::ifstream in(filename.c_str(), std::ios::binary);
  if (!in) std::abort();
  in.read(reinterpret_cast<char *>(state->component.data()), width * height * sizeof(int));
  if (!in) std::abort();
  return state;
}

bool GetPath(void *data, xyLoc s, xyLoc g, std::vector<xyLoc> &path) {
  State *state = static_cast<State *>(data);
  const int w = state->map->width;
  if (state->component[s.y * w + s.x] != state->component[g.y * w + g.x]) return true;
  std::vector<xyLoc> found = state->map->search(s, g);
  path.insert(path.end(), found.begin(), found.end());
  return true;
}

std::string GetName() { return "test-preprocess"; }
