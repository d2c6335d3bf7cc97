// Dijkstra under octile (8 neighbours, diagonals sqrt(2), no corner cutting) for the test entries.
#ifndef TEST_OCTILE_H
#define TEST_OCTILE_H
#include <cmath>
#include <queue>
#include <vector>
#include "Entry.h"

struct OctileMap {
  std::vector<bool> free;
  int width = 0, height = 0;
  std::vector<double> dist;
  std::vector<int> parent;

  bool open(int x, int y) const {
    return x >= 0 && y >= 0 && x < width && y < height && free[y * width + x];
  }

  // The optimal path from s to g as waypoints (the cells where the direction changes).
  std::vector<xyLoc> search(xyLoc s, xyLoc g) {
    const int n = width * height;
    dist.assign(n, INFINITY);
    parent.assign(n, -1);
    typedef std::pair<double, int> item;
    std::priority_queue<item, std::vector<item>, std::greater<item>> open_list;
    const int start = s.y * width + s.x, goal = g.y * width + g.x;
    dist[start] = 0;
    open_list.push(item(0, start));
    while (!open_list.empty()) {
      item top = open_list.top();
      open_list.pop();
      int v = top.second;
      if (top.first > dist[v]) continue;
      if (v == goal) break;
      int x = v % width, y = v / width;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          if (!dx && !dy) continue;
          if (!open(x + dx, y + dy)) continue;
          if (dx && dy && (!open(x + dx, y) || !open(x, y + dy))) continue;
          int w = (y + dy) * width + (x + dx);
          double d = dist[v] + (dx && dy ? std::sqrt(2.0) : 1.0);
          if (d < dist[w] - 1e-12) {
            dist[w] = d;
            parent[w] = v;
            open_list.push(item(d, w));
          }
        }
    }
    std::vector<xyLoc> cells;
    if (dist[goal] == INFINITY) return cells;
    for (int v = goal; v != -1; v = parent[v]) {
      xyLoc c;
      c.x = v % width;
      c.y = v / width;
      cells.insert(cells.begin(), c);
    }
    std::vector<xyLoc> waypoints;  // keep the turning points only
    for (size_t i = 0; i < cells.size(); ++i) {
      if (i > 0 && i + 1 < cells.size()) {
        int ax = cells[i].x - cells[i - 1].x, ay = cells[i].y - cells[i - 1].y;
        int bx = cells[i + 1].x - cells[i].x, by = cells[i + 1].y - cells[i].y;
        if (ax == bx && ay == by) continue;
      }
      waypoints.push_back(cells[i]);
    }
    return waypoints;
  }
};

inline OctileMap *new_map(const std::vector<bool> &bits, int width, int height) {
  OctileMap *m = new OctileMap;
  m->free = bits;
  m->width = width;
  m->height = height;
  return m;
}
#endif
