// An incremental entry: GetPath appends at most two waypoints per call and returns false until
// the path is complete, continuing from the state it keeps.
#include "Entry.h"
#include "octile.h"

namespace {
struct State {
  OctileMap *map;
  std::vector<xyLoc> pending;
  size_t next = 0;
  bool searching = false;
};
}  // namespace

void PreprocessMap(const std::vector<bool> &, int, int, const std::string &) {}

void *PrepareForSearch(const std::vector<bool> &bits, int width, int height, const std::string &) {
  State *state = new State;
  state->map = new_map(bits, width, height);
  return state;
}

bool GetPath(void *data, xyLoc s, xyLoc g, std::vector<xyLoc> &path) {
  State *state = static_cast<State *>(data);
  if (!state->searching) {
    state->pending = state->map->search(s, g);
    state->next = 0;
    state->searching = true;
  }
  for (int i = 0; i < 2 && state->next < state->pending.size(); ++i)
    path.push_back(state->pending[state->next++]);
  if (state->next < state->pending.size()) return false;
  state->searching = false;
  return true;
}

std::string GetName() { return "test-incremental"; }
