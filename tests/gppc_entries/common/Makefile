CXX = g++
CXXFLAGS = -O2 -std=c++17 -Wall

all:
	$(CXX) $(CXXFLAGS) -o run *.cpp
