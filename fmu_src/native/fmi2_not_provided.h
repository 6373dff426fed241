/*
 * The FMI 2.0 co-simulation functions this project's FMUs do not provide: one list, with the reason
 * each is refused, for the native FMUs (fmi2_functions.c) and the pythonfmu FMUs' status shim
 * (fmu_src/fmi2_status_shim.c), so that both answer every call with the same fmi2Error and message.
 *
 * The includer declares `static fmi2Status not_provided(fmi2Component instance, const char *call,
 * const char *why)` first; this header then defines every function of the list over it.
 */
#ifndef DIPOLE_FMI2_NOT_PROVIDED_H
#define DIPOLE_FMI2_NOT_PROVIDED_H

#define FMI2_NOT_PROVIDED(X) \
    X(fmi2CancelStep, (fmi2Component instance), \
      "doStep is never asynchronous here (canRunAsynchronuously is false)") \
    X(fmi2SetRealInputDerivatives, (fmi2Component instance, const fmi2ValueReference vr[], size_t nvr, \
                                    const fmi2Integer order[], const fmi2Real value[]), \
      "not provided (canInterpolateInputs is false)") \
    X(fmi2GetRealOutputDerivatives, (fmi2Component instance, const fmi2ValueReference vr[], size_t nvr, \
                                     const fmi2Integer order[], fmi2Real value[]), \
      "not provided (maxOutputDerivativeOrder is 0)")

/* the derivatives: the pythonfmu FMUs' shim refuses them (the native FMUs, which define FMI2_NATIVE,
   implement them) */
#define FMI2_NATIVE_ONLY(X) \
    X(fmi2GetDirectionalDerivative, (fmi2Component instance, const fmi2ValueReference vUnknown_ref[], size_t nUnknown, \
                                     const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[], \
                                     fmi2Real dvUnknown[]), \
      "not provided (providesDirectionalDerivative is false)")

#if defined(__GNUC__) || defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
#define DEFINE_NOT_PROVIDED(name, params, why) \
    fmi2Status name params { return not_provided(instance, #name, why); }
FMI2_NOT_PROVIDED(DEFINE_NOT_PROVIDED)
#ifndef FMI2_NATIVE
FMI2_NATIVE_ONLY(DEFINE_NOT_PROVIDED)
#endif
#undef DEFINE_NOT_PROVIDED
#if defined(__GNUC__) || defined(__clang__)
#pragma GCC diagnostic pop
#endif

#endif
