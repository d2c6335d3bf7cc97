// The harness's main.cpp stands here in a real entry; gridbench's build replaces it.
#error "this placeholder must be replaced by gridbench's driver"
