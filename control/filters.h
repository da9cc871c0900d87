#pragma once
// Discrete filters used by the estimators and strategies. Plain value types; step() neither
// allocates nor throws.
#include <cmath>

namespace matbench::control {

//! First-order low-pass 1/(tau s + 1), discretised exactly for a zero-order-held input:
//! y_k = y_{k-1} + (1 - exp(-dt/tau)) (x_k - y_{k-1}). tau = 0 passes the input through.
class LowPass {
 public:
  explicit LowPass(double tau_s = 0) : tau_(tau_s) {}
  void set_tau(double tau_s) { tau_ = tau_s; }
  double tau() const { return tau_; }
  //! Start at x (no transient).
  void reset(double x = 0) {
    y_ = x;
    primed_ = false;
  }
  double step(double x, double dt) {
    if (!primed_) {
      y_ = x;
      primed_ = true;
      return y_;
    }
    if (tau_ <= 0 || dt <= 0) {
      y_ = tau_ <= 0 ? x : y_;
      return y_;
    }
    y_ += (1.0 - std::exp(-dt / tau_)) * (x - y_);
    return y_;
  }
  double value() const { return y_; }

 private:
  double tau_ = 0;
  double y_ = 0;
  bool primed_ = false;
};

//! Slew-rate limiter: moves toward the target by at most rate*dt per step.
class RateLimiter {
 public:
  void reset(double y = 0) { y_ = y; }
  double step(double target, double rate, double dt) {
    const double d = rate * dt;
    if (target > y_ + d)
      y_ += d;
    else if (target < y_ - d)
      y_ -= d;
    else
      y_ = target;
    return y_;
  }
  double value() const { return y_; }

 private:
  double y_ = 0;
};

}  // namespace matbench::control
