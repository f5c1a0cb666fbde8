// ViSP's classical IBVS step, timed: the anchor of `sensiservo bench` (docs/performance.md).
//
//   visp_ibvs_bench CALLS REPEATS < scene.txt     one-shot: the median of REPEATS blocks
//   visp_ibvs_bench --serve < requests           long-lived: one block per request line
//
// scene.txt: 24 numbers, the 4 current points (x y Z, normalized coordinates and depth in m)
// then the 4 desired points (x y Z). The task is ViSP's textbook 4-point IBVS: vpFeaturePoint,
// vpServo::EYEINHAND_CAMERA, the interaction matrix at the CURRENT features and their true
// depth, its pseudo-inverse, a constant gain. Timed: vpServo::computeControlLaw(), which
// rebuilds the 8x6 interaction matrix, pseudo-inverts it and applies the gain on every call.
// Printed: one JSON object with the median over REPEATS blocks of the mean time of CALLS
// calls (us), and the velocity of one call (so the caller can check the task is the one it
// meant, against its own IBVS).
//
//
// --serve (`ViSPHarness` of benchmarks/references.py, the paired rounds of `sensiservo bench`):
// reads the 24 numbers of the scene, prints one JSON line {"visp_version", "velocity"}, then
// for each request line "CALLS" times one block of CALLS calls and prints one line, the mean
// time per call in us; "quit" or end of input ends it. The process and its task live across
// the requests, so ViSP's step is timed warm, as ours is in the same Python process; the caller
// does the warm-up blocks on both sides alike. Every line of output is flushed at once.
//
// Built by `visp_reference` of benchmarks/references.py with
//   g++ -O2 visp_ibvs_bench.cpp $(pkg-config --cflags --libs visp)
// (Debian/Ubuntu: `apt-get install libvisp-dev pkg-config g++`).

#include <visp3/core/vpConfig.h>
#include <visp3/visual_features/vpFeaturePoint.h>
#include <visp3/vs/vpServo.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#define SENSISERVO_STR2(x) #x
#define SENSISERVO_STR(x) SENSISERVO_STR2(x)

static const int N_POINTS = 4;
static const double GAIN = 0.5;  // the cost does not depend on it

// ViSP's task for the scene on stdin; it must stay where it is built (vpServo keeps pointers to
// the features)
struct Task {
  vpFeaturePoint current[N_POINTS], desired[N_POINTS];
  vpServo servo;
  vpColVector velocity;  // of the first call
};

static bool load_task(Task &t)
{
  double xyz[2 * N_POINTS * 3];
  for (double &v : xyz) {
    if (!(std::cin >> v)) {
      std::fprintf(stderr, "expected 24 numbers on stdin\n");
      return false;
    }
  }
  t.servo.setServo(vpServo::EYEINHAND_CAMERA);
  t.servo.setInteractionMatrixType(vpServo::CURRENT, vpServo::PSEUDO_INVERSE);
  t.servo.setLambda(GAIN);
  for (int i = 0; i < N_POINTS; ++i) {
    const double *c = xyz + 3 * i, *d = xyz + 3 * (N_POINTS + i);
    t.current[i].buildFrom(c[0], c[1], c[2]);
    t.desired[i].buildFrom(d[0], d[1], d[2]);
    t.servo.addFeature(t.current[i], t.desired[i]);
  }
  t.velocity = t.servo.computeControlLaw();
  return true;
}

// mean time of one call (us) over a block of `calls` calls; `sink` keeps every result alive
static double block_us(vpServo &task, long calls, double &sink)
{
  const auto t0 = std::chrono::steady_clock::now();
  for (long i = 0; i < calls; ++i)
    sink += task.computeControlLaw()[0];
  const auto t1 = std::chrono::steady_clock::now();
  return std::chrono::duration<double, std::micro>(t1 - t0).count() / calls;
}

static void print_velocity(const vpColVector &v)
{
  for (unsigned int i = 0; i < v.size(); ++i)
    std::printf("%s%.17g", i ? ", " : "", v[i]);
}

static int serve()
{
  Task task;
  if (!load_task(task))
    return 2;
  std::printf("{\"visp_version\": \"%s\", \"gain\": %g, \"velocity\": [", SENSISERVO_STR(VISP_VERSION), GAIN);
  print_velocity(task.velocity);
  std::printf("]}\n");
  std::fflush(stdout);
  double sink = 0.0;
  std::string line;
  std::getline(std::cin, line);  // the rest of the scene's line
  while (std::getline(std::cin, line)) {
    if (line == "quit")
      break;
    const long calls = std::atol(line.c_str());
    if (calls < 1) {
      std::fprintf(stderr, "a request is CALLS >= 1 or quit, got '%s'\n", line.c_str());
      return 2;
    }
    std::printf("%.9g\n", block_us(task.servo, calls, sink));
    std::fflush(stdout);
  }
  std::fprintf(stderr, "checksum %.17g\n", sink);
  return 0;
}

int main(int argc, char **argv)
{
  if (argc == 2 && std::string(argv[1]) == "--serve")
    return serve();
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s CALLS REPEATS < scene.txt | %s --serve < requests (24 numbers: 4 x (x y Z) current, then desired)\n", argv[0], argv[0]);
    return 2;
  }
  const long calls = std::atol(argv[1]);
  const long repeats = std::atol(argv[2]);
  if (calls < 1 || repeats < 1) {
    std::fprintf(stderr, "CALLS and REPEATS must be >= 1\n");
    return 2;
  }
  Task task;
  if (!load_task(task))
    return 2;
  double sink = 0.0;  // keeps every call's result alive
  for (long i = 0; i < std::max(10L, calls / 5); ++i)  // warm-up
    sink += task.servo.computeControlLaw()[0];

  std::vector<double> blocks;
  for (long r = 0; r < repeats; ++r)
    blocks.push_back(block_us(task.servo, calls, sink));
  std::sort(blocks.begin(), blocks.end());
  const size_t n = blocks.size();
  const double median = n % 2 ? blocks[n / 2] : 0.5 * (blocks[n / 2 - 1] + blocks[n / 2]);

  std::printf("{\"visp_version\": \"%s\", \"visp_ibvs_step_us\": %.6g, \"calls\": %ld, \"repeats\": %ld, \"gain\": %g, \"velocity\": [",
              SENSISERVO_STR(VISP_VERSION), median, calls, repeats, GAIN);
  print_velocity(task.velocity);
  std::printf("], \"checksum\": %.17g}\n", sink);
  return 0;
}
