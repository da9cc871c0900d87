#pragma once
// Engagement and update cadence shared by the slip-reference MAT strategies that work on
// discrete differences (SG, FLC): while the slip controller is not engaged they hold their
// start command; the first engaged period primes the differences; from then on they update
// every `interval` seconds (counting that first period). Plain value type, no allocation.
namespace matbench::control {

class SearchCadence {
 public:
  struct Tick {
    bool idle = false;    //!< slip control not engaged: hold the start command
    bool first = false;   //!< first engaged period: prime the discrete differences
    bool update = false;  //!< an update interval has elapsed: evaluate and move the command
  };

  Tick step(bool active, double dt, double interval) {
    Tick t;
    if (!active) {
      engaged_ = false;
      t.idle = true;
      return t;
    }
    if (!engaged_) {
      engaged_ = true;
      timer_ = 0;
      t.first = true;
    }
    timer_ += dt;
    if (timer_ >= interval) {
      timer_ = 0;
      t.update = true;
    }
    return t;
  }
  void reset() {
    engaged_ = false;
    timer_ = 0;
  }

 private:
  double timer_ = 0;  // [s] since the last update
  bool engaged_ = false;
};

}  // namespace matbench::control
