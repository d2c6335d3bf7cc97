// The four functions of the GPPC entry interface (the harness's Entry.h, written for the tests).
#ifndef GPPC_ENTRY_H
#define GPPC_ENTRY_H
#include <string>
#include <vector>
#include "GPPC.h"
typedef GPPC::xyLoc xyLoc;
void PreprocessMap(const std::vector<bool> &bits, int width, int height, const std::string &filename);
void *PrepareForSearch(const std::vector<bool> &bits, int width, int height, const std::string &filename);
bool GetPath(void *data, xyLoc s, xyLoc g, std::vector<xyLoc> &path);
std::string GetName();
#endif
