/* What CPython does with floats, where C does it differently, for the native twins.
 *
 * The models in cam_cosim_fmus.models are plain Python float arithmetic. C's +, -, *, / and
 * sqrt round exactly as CPython's do (IEEE 754 binary64, no contraction: the twins are
 * compiled with -ffp-contract=off), and math.sin, cos, tan, exp, log, atan2, tanh, fmod and
 * copysign are the same libm calls. What differs is below: Python's % and ** on floats,
 * Python's min and max (which keep the first argument on ties and NaNs), and repr (for
 * messages that read like the Python ones).
 */
#ifndef CAM_PYMATH_H
#define CAM_PYMATH_H

/* Size of the buffer py_repr writes. */
#define PY_REPR_SIZE 32
/* Size of the message buffer the model functions fill when they refuse their arguments
 * (where the Python function raises ValueError). */
#define CAM_ERROR_SIZE 512

/* x % y on floats: the result has the sign of y (CPython's float_rem). */
double py_fmod(double x, double y);
/* x ** y on floats with a real result (CPython's float_pow): libm's pow, called out of
 * line so that the compiler cannot replace pow(x, 2.0) by x*x. */
double py_pow(double x, double y);
/* repr(x): the shortest string that reads back as x, in Python's layout. Returns buf. */
char *py_repr(double x, char buf[PY_REPR_SIZE]);

/* min(a, b) and max(a, b): b only if it compares strictly below (above) a. */
static inline double py_min(double a, double b) { return b < a ? b : a; }
static inline double py_max(double a, double b) { return b > a ? b : a; }

#endif
