// gridbench's driver for a GPPC entry: compiled by the entry's own build in place of the
// competition harness's main.cpp (gridbench.gppc copies the entry and puts this file there).
//
// Run as `run --gridbench-driver IN OUT MEMORY_MB PARENT_PID`, it speaks a line protocol on the
// private file descriptors IN (commands) and OUT (replies). fd 0 is /dev/null and fd 1 is fd 2,
// so an entry's prints never reach the protocol. Every command starts with a sequence number,
// echoed by its reply:
//   SEQ NAME                                 -> SEQ OK <GetName()>
//   SEQ MAP W H, then lines: filename, W*H of '0'/'1' (row-major, '1' = traversable)
//                                            -> SEQ OK
//   SEQ PRE                                  -> SEQ OK <ns>        (PreprocessMap)
//   SEQ LOAD                                 -> SEQ OK <ns>        (PrepareForSearch)
//   SEQ PATH SX SY GX GY                     -> SEQ OK CALLS NS FIRST20_NS MAX_NS N X1 Y1 ...
//                                               (GetPath, called again while it returns false)
// A failure is `SEQ ERR KIND message` (KIND: memory, exception, protocol). The driver ends at
// EOF on IN, and with its parent (PR_SET_PDEATHSIG on Linux).
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <fcntl.h>
#include <new>
#include <sstream>
#include <string>
#include <sys/resource.h>
#include <unistd.h>
#include <vector>
#ifdef __linux__
#include <sys/prctl.h>
#endif

#include "Entry.h"

namespace {

int proto_in = -1;
int proto_out = -1;
std::string inbuf;
size_t inpos = 0;

bool read_line(std::string &line) {
  for (;;) {
    size_t nl = inbuf.find('\n', inpos);
    if (nl != std::string::npos) {
      line.assign(inbuf, inpos, nl - inpos);
      inpos = nl + 1;
      if (inpos == inbuf.size()) {
        inbuf.clear();
        inpos = 0;
      }
      return true;
    }
    char chunk[1 << 16];
    ssize_t n = read(proto_in, chunk, sizeof chunk);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    inbuf.append(chunk, static_cast<size_t>(n));
  }
}

void reply(const std::string &text) {
  std::string out = text + "\n";
  const char *p = out.data();
  size_t left = out.size();
  while (left > 0) {
    ssize_t n = write(proto_out, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) _exit(3);  // gridbench is gone
    p += n;
    left -= static_cast<size_t>(n);
  }
}

std::string one_line(std::string text) {
  for (char &c : text)
    if (c == '\n' || c == '\r') c = ' ';
  return text.substr(0, 300);
}

long long now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// The map and the entry's state: named lvalues, so that entries declaring non-const
// reference parameters compile too.
std::vector<bool> bits;
int width = 0;
int height = 0;
std::string filename;
void *data = nullptr;
std::vector<xyLoc> path;

std::string do_path(std::istringstream &args) {
  long sx, sy, gx, gy;
  if (!(args >> sx >> sy >> gx >> gy)) return "ERR protocol bad PATH arguments";
  xyLoc s, g;
  s.x = static_cast<decltype(s.x)>(sx);
  s.y = static_cast<decltype(s.y)>(sy);
  g.x = static_cast<decltype(g.x)>(gx);
  g.y = static_cast<decltype(g.y)>(gy);
  path.clear();
  long long total = 0, first20 = 0, longest = 0;
  long calls = 0;
  bool done = false, first_done = false;
  double length = 0;
  size_t measured = 0;  // path[0 .. measured] is summed in length
  while (!done) {
    long long t0 = now_ns();
    done = GetPath(data, s, g, path);
    long long step = now_ns() - t0;
    ++calls;
    total += step;
    if (step > longest) longest = step;
    if (!first_done) {  // the harness's "first 20 steps" time
      first20 += step;
      for (; measured + 1 < path.size(); ++measured) {
        double dx = path[measured + 1].x - path[measured].x;
        double dy = path[measured + 1].y - path[measured].y;
        length += std::sqrt(dx * dx + dy * dy);
      }
      first_done = length >= 20 - 1e-6;
    }
  }
  std::string out = "OK " + std::to_string(calls) + " " + std::to_string(total) + " " +
                    std::to_string(first20) + " " + std::to_string(longest) + " " +
                    std::to_string(path.size());
  out.reserve(out.size() + path.size() * 12);
  for (const xyLoc &p : path) {
    out += ' ';
    out += std::to_string(static_cast<long>(p.x));
    out += ' ';
    out += std::to_string(static_cast<long>(p.y));
  }
  return out;
}

std::string do_map(std::istringstream &args) {
  long w, h;
  if (!(args >> w >> h) || w <= 0 || h <= 0) return "ERR protocol bad MAP size";
  std::string cells;
  if (!read_line(filename) || !read_line(cells)) _exit(0);
  if (static_cast<long>(cells.size()) != w * h) return "ERR protocol MAP cells do not match size";
  width = static_cast<int>(w);
  height = static_cast<int>(h);
  bits.assign(cells.size(), false);
  for (size_t i = 0; i < cells.size(); ++i) bits[i] = cells[i] == '1';
  return "OK";
}

// The entry function a command calls, for messages.
std::string called(const std::string &verb) {
  if (verb == "NAME") return "GetName";
  if (verb == "PRE") return "PreprocessMap";
  if (verb == "LOAD") return "PrepareForSearch";
  if (verb == "PATH") return "GetPath";
  return one_line(verb);
}

std::string command(const std::string &verb, std::istringstream &args) {
  if (verb == "NAME") return "OK " + one_line(GetName());
  if (verb == "MAP") return do_map(args);
  if (verb == "PRE") {
    long long t0 = now_ns();
    PreprocessMap(bits, width, height, filename);
    return "OK " + std::to_string(now_ns() - t0);
  }
  if (verb == "LOAD") {
    long long t0 = now_ns();
    data = PrepareForSearch(bits, width, height, filename);
    return "OK " + std::to_string(now_ns() - t0);
  }
  if (verb == "PATH") return do_path(args);
  return "ERR protocol unknown command " + one_line(verb);
}

}  // namespace

int main(int argc, char **argv) {
  if (argc != 6 || std::strcmp(argv[1], "--gridbench-driver") != 0) {
    std::fprintf(stderr,
                 "%s: this entry was built by gridbench with its own driver in place of the "
                 "GPPC harness; run it through gridbench (planner gppc:NAME)\n",
                 argv[0]);
    return 2;
  }
  proto_in = std::atoi(argv[2]);
  proto_out = std::atoi(argv[3]);
  long memory_mb = std::atol(argv[4]);
  long parent = std::atol(argv[5]);
#ifdef __linux__
  prctl(PR_SET_PDEATHSIG, SIGKILL, 0, 0, 0);
#endif
  if (static_cast<long>(getppid()) != parent) return 1;  // gridbench died before we started
  fcntl(proto_in, F_SETFD, FD_CLOEXEC);
  fcntl(proto_out, F_SETFD, FD_CLOEXEC);
  int devnull = open("/dev/null", O_RDONLY);
  if (devnull >= 0) {
    dup2(devnull, 0);
    close(devnull);
  }
  dup2(2, 1);  // the entry's stdout goes where its stderr goes, never to the protocol
  if (memory_mb > 0) {
    struct rlimit limit;
    limit.rlim_cur = limit.rlim_max = static_cast<rlim_t>(memory_mb) * 1024 * 1024;
    setrlimit(RLIMIT_AS, &limit);
  }
  std::string line;
  while (read_line(line)) {
    std::istringstream args(line);
    std::string seq, verb;
    args >> seq >> verb;
    std::string out;
    try {
      out = command(verb, args);
    } catch (const std::bad_alloc &) {
      out = "ERR memory std::bad_alloc in " + called(verb);
    } catch (const std::exception &exc) {
      out = "ERR exception " + called(verb) + " threw " + one_line(exc.what());
    } catch (...) {
      out = "ERR exception " + called(verb) + " threw something that is not a std::exception";
    }
    std::fflush(stdout);
    reply(seq + " " + out);
  }
  return 0;
}
