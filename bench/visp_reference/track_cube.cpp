// Reference poses for bench/locate_real.py, independent of servograsp's code: ViSP's model-based tracker
// (vpMbGenericTracker, moving edges + KLT points) run frame to frame over ViSP's `mbt/cube` sequence,
// initialised from the sequence's own `cube.0.pos`, with the `cube.xml` camera and tracker settings.
//
// Build:  g++ -O2 -o /tmp/track_cube bench/visp_reference/track_cube.cpp $(pkg-config --cflags --libs visp)
//
// Modes:
//   track_cube track DATA_DIR bench/visp_reference/cube_reference.csv
//       one line per frame: frame, camera_T_object as translation (m) and theta-u (rad), ViSP's projection
//       error (mean angle in degrees between the projected model edges' normals and the image gradient at their
//       sample points, vpMbTracker::getProjectionError), the number of moving-edge sites used, and the RMS of
//       the tracker's residual vector.
//   track_cube peer DATA_DIR GUESS_CSV ITERS OUT_CSV
//       the peer figure: on each frame alone, the edge tracker is started from the rough guess in GUESS_CSV
//       (frame, fx, fy, cx, cy, tx, ty, tz, tux, tuy, tuz: the guess's own camera) and run ITERS times on that
//       one image; prints frame, the pose reached, the projection error and the CPU seconds.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <visp3/core/vpCameraParameters.h>
#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpImage.h>
#include <visp3/core/vpPoseVector.h>
#include <visp3/io/vpImageIo.h>
#include <visp3/mbt/vpMbGenericTracker.h>

namespace {

std::string frame_path(const std::string &dir, int i) {
  char name[64];
  std::snprintf(name, sizeof name, "/mbt/cube/image%04d.pgm", i);
  return dir + name;
}

double cpu_seconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

void print_pose(std::FILE *out, int frame, const vpHomogeneousMatrix &cMo) {
  vpPoseVector p(cMo);
  std::fprintf(out, "%d,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f", frame, p[0], p[1], p[2], p[3], p[4], p[5]);
}

double residual_rms(vpMbGenericTracker &tracker) {
  vpColVector e = tracker.getError();
  if (e.getRows() == 0) return -1.0;
  return std::sqrt(e.sumSquare() / e.getRows());
}

void configure(vpMbGenericTracker &tracker, const std::string &dir, int type) {
  tracker.setTrackerType(type);
  tracker.loadConfigFile(dir + "/mbt/cube.xml", false);
  tracker.loadModel(dir + "/mbt/cube.cao", false);
  tracker.setProjectionErrorComputation(true);
  tracker.setDisplayFeatures(false);
}

int track(const std::string &dir, std::FILE *out) {
  vpMbGenericTracker tracker(1, vpMbGenericTracker::EDGE_TRACKER | vpMbGenericTracker::KLT_TRACKER);
  configure(tracker, dir, vpMbGenericTracker::EDGE_TRACKER | vpMbGenericTracker::KLT_TRACKER);
  std::ifstream pos(dir + "/mbt/cube.0.pos");
  vpPoseVector p0;
  for (unsigned int k = 0; k < 6; ++k) pos >> p0[k];
  if (!pos) {
    std::cerr << "cannot read " << dir << "/mbt/cube.0.pos\n";
    return 2;
  }
  std::fprintf(out,
               "# ViSP %d.%d.%d vpMbGenericTracker (moving edges + KLT), frame to frame over visp-images-data's "
               "mbt/cube sequence, initialised from mbt/cube.0.pos, camera and tracker settings of mbt/cube.xml; "
               "produced by bench/visp_reference/track_cube.cpp (track mode)\n",
               VISP_VERSION_MAJOR, VISP_VERSION_MINOR, VISP_VERSION_PATCH);
  std::fprintf(out, "frame,tx,ty,tz,tux,tuy,tuz,projection_error_deg,edge_sites,residual_rms\n");
  vpImage<unsigned char> I;
  for (int i = 0;; ++i) {
    std::ifstream probe(frame_path(dir, i));
    if (!probe) break;
    vpImageIo::read(I, frame_path(dir, i));
    if (i == 0) tracker.initFromPose(I, vpHomogeneousMatrix(p0));
    tracker.track(I);
    vpHomogeneousMatrix cMo;
    tracker.getPose(cMo);
    print_pose(out, i, cMo);
    std::fprintf(out, ",%.4f,%u,%.6f\n", tracker.getProjectionError(), tracker.getNbFeaturesEdge(),
                residual_rms(tracker));
  }
  return 0;
}

int peer(const std::string &dir, const std::string &guesses, int iters, std::FILE *out) {
  std::ifstream in(guesses);
  if (!in) {
    std::cerr << "cannot read " << guesses << "\n";
    return 2;
  }
  std::fprintf(out, "frame,tx,ty,tz,tux,tuy,tuz,projection_error_deg,cpu_s\n");
  std::string line;
  std::getline(in, line);  // header
  vpImage<unsigned char> I;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::vector<double> v;
    std::string cell;
    while (std::getline(ss, cell, ',')) v.push_back(std::stod(cell));
    if (v.size() != 11) continue;
    int frame = static_cast<int>(v[0]);
    vpImageIo::read(I, frame_path(dir, frame));
    vpMbGenericTracker tracker(1, vpMbGenericTracker::EDGE_TRACKER);
    configure(tracker, dir, vpMbGenericTracker::EDGE_TRACKER);
    vpCameraParameters cam(v[1], v[2], v[3], v[4]);
    tracker.setCameraParameters(cam);
    vpPoseVector g(v[5], v[6], v[7], v[8], v[9], v[10]);
    double t0 = cpu_seconds();
    vpHomogeneousMatrix cMo(g);
    tracker.initFromPose(I, cMo);
    try {
      for (int k = 0; k < iters; ++k) tracker.track(I);
    } catch (const vpException &) {
      // lost: keep the last pose
    }
    tracker.getPose(cMo);
    double t1 = cpu_seconds();
    print_pose(out, frame, cMo);
    std::fprintf(out, ",%.4f,%.6f\n", tracker.getProjectionError(), t1 - t0);
  }
  return 0;
}

}  // namespace

int main(int argc, char **argv) {
  try {
    std::string mode = argc > 1 ? argv[1] : "";
    if ((mode == "track" && argc == 4) || (mode == "peer" && argc == 6)) {
      std::FILE *out = std::fopen(argv[argc - 1], "w");
      if (!out) {
        std::cerr << "cannot write " << argv[argc - 1] << "\n";
        return 2;
      }
      int rc = mode == "track" ? track(argv[2], out) : peer(argv[2], argv[3], std::atoi(argv[4]), out);
      std::fclose(out);
      return rc;
    }
  } catch (const vpException &e) {
    std::cerr << "ViSP: " << e.getMessage() << "\n";
    return 3;
  }
  std::cerr << "usage: track_cube track DATA_DIR OUT_CSV | track_cube peer DATA_DIR GUESS_CSV ITERS OUT_CSV\n";
  return 2;
}
