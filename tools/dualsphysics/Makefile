# Builds mkcase3d (the 3D case generator) against DualSPHysics' own sources in an extracted
# tree (JPartDataBi4/JBinaryData and their small dependencies), with the flags the peer's
# build.sh uses for its mkcase (../shared/peers/dualsphysics/Makefile):
#   make -C tools/dualsphysics DSPH_ROOT=/tmp/dsph        ->  $DSPH_ROOT/bin/mkcase3d
# The objects go to $DSPH_ROOT/build/gen3d, outside the repository.
HERE      := $(dir $(abspath $(lastword $(MAKEFILE_LIST))))
DSPH_ROOT ?= /tmp/dsph
DSPH_SRC  ?= $(DSPH_ROOT)/src_tree
BUILD     ?= $(DSPH_ROOT)/build/gen3d
BINDIR    ?= $(DSPH_ROOT)/bin
SRC       := $(DSPH_SRC)/src/source
CXX       ?= g++
CXXFLAGS  ?= -O2 -std=c++11
DSPH_CPP  := JPartDataBi4.cpp JPartDataHead.cpp JBinaryData.cpp Functions.cpp JObject.cpp JException.cpp
DOBJS     := $(addprefix $(BUILD)/,$(DSPH_CPP:.cpp=.o))
OBJS      := $(BUILD)/mkcase3d.o $(DOBJS)

all: $(BINDIR)/mkcase3d

$(SRC)/JPartDataBi4.h:
	@echo "tools/dualsphysics: $(SRC) has no DualSPHysics sources (extract them first: see ../shared/peers/dualsphysics/README.md)" >&2; exit 1

$(BINDIR)/mkcase3d: $(OBJS) | $(BINDIR)
	$(CXX) $(OBJS) -o $@

$(BUILD)/mkcase3d.o: $(HERE)mkcase3d.cpp $(SRC)/JPartDataBi4.h | $(BUILD)
	$(CXX) $(CXXFLAGS) -I$(SRC) -c $< -o $@

$(BUILD)/%.o: $(SRC)/%.cpp | $(BUILD)
	$(CXX) $(CXXFLAGS) -I$(SRC) -c $< -o $@

$(BUILD) $(BINDIR):
	mkdir -p $@

clean:
	rm -rf $(BUILD) $(BINDIR)/mkcase3d

.PHONY: all clean
