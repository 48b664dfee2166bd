/* Exact zero-order hold of x' = A x + B w (port of fmus/models/linear.py). Row-major matrices. */
#ifndef ESCMRAC_ZOH_H
#define ESCMRAC_ZOH_H

#define ZOH_MAX 16 /* largest n + m handled (stack arrays, no allocation) */

/* C = A B for A (n x k), B (k x m). C must not alias A or B. */
void matrixMultiply(int n, int k, int m, const double *a, const double *b, double *c);
/* Solve A X = B in place (A n x n is overwritten by its LU factors, B n x m by X); partial
 * pivoting as LAPACK dgesv. Returns 0 if A is singular. */
int linearSolve(int n, int m, double *a, double *b);
/* e^A for A (n x n), n <= ZOH_MAX: scaling and squaring with a Pade approximant of degree
 * 3..13 (Higham, SIAM J. Matrix Anal. Appl. 26(4), 2005), as linear.py expm. Returns 0 if A
 * is not finite or n too large. */
int matrixExponential(int n, const double *a, double *result);
/* (Phi, Gamma) with x(t+h) = Phi x(t) + Gamma w for w held on [t, t+h): expm([[A, B], [0, 0]] h)
 * (Van Loan), exact for any A. A n x n, B n x m, Phi n x n, Gamma n x m. Returns 0 on failure. */
int zeroOrderHold(int n, int m, const double *a, const double *b, double h, double *phi, double *gamma);

/* One exact step: state := Phi state + Gamma w (Phi n x n, Gamma n x m; state n, w m). */
void zohAdvance(int n, int m, const double *phi, const double *gamma, double *state, const double *w);

#endif
